"""Certificates for the TLS tests, made with the `openssl` command (Debian
package openssl) in a temp folder: a CA, a server certificate for
127.0.0.1 and localhost, a client certificate signed by the CA, and a
second CA with a client certificate of its own (one the server must
refuse). Keys are EC P-256, valid for a day."""

import os
import shutil
import subprocess
import tempfile


class Certificates:
    """PEM files in `folder`: ca.pem, server.pem/server.key, client.pem/
    client.key (signed by ca), other-ca.pem, other-client.pem/
    other-client.key (signed by other-ca). remove() deletes them."""

    def __init__(self):
        self.openssl = shutil.which("openssl")
        if self.openssl is None:
            raise RuntimeError("the TLS tests need the openssl command "
                               "(scripts/install-deps.sh installs it)")
        self.folder = tempfile.mkdtemp(prefix="wentwrong-py-certs-")
        self._ca("ca", "wentwrong test CA")
        self._signed("server", "ca", "127.0.0.1",
                     "subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                     "extendedKeyUsage=serverAuth\n")
        self._signed("client", "ca", "robot-7",
                     "extendedKeyUsage=clientAuth\n")
        self._ca("other-ca", "another CA")
        self._signed("other-client", "other-ca", "intruder",
                     "extendedKeyUsage=clientAuth\n")

    def path(self, name):
        return os.path.join(self.folder, name)

    def remove(self):
        shutil.rmtree(self.folder, ignore_errors=True)

    def _run(self, *args):
        result = subprocess.run([self.openssl, *args], cwd=self.folder,
                                capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"openssl {' '.join(args)} failed: "
                               f"{result.stderr}")

    def _key(self, name):
        self._run("ecparam", "-name", "prime256v1", "-genkey", "-noout",
                  "-out", f"{name}.key")

    def _ca(self, name, subject):
        self._key(name)
        self._run("req", "-x509", "-new", "-key", f"{name}.key", "-sha256",
                  "-days", "1", "-subj", f"/CN={subject}", "-out",
                  f"{name}.pem", "-addext", "basicConstraints=critical,CA:TRUE",
                  "-addext", "keyUsage=critical,keyCertSign,cRLSign")

    def _signed(self, name, ca, subject, extensions):
        self._key(name)
        self._run("req", "-new", "-key", f"{name}.key", "-subj",
                  f"/CN={subject}", "-out", f"{name}.csr")
        with open(self.path(f"{name}.ext"), "w") as f:
            f.write(extensions)
        self._run("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem",
                  "-CAkey", f"{ca}.key", "-CAcreateserial", "-days", "1",
                  "-sha256", "-extfile", f"{name}.ext", "-out", f"{name}.pem")
