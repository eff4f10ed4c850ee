"""TLS and bearer tokens for the Client's channels and calls.

    tls = Tls(ca="ca.pem")                                # TLS
    tls = Tls(ca="ca.pem", cert="robot.pem", key="robot.key")  # mutual TLS
    client = Client("wentwrong.example:50051", tls=tls, token="s3cret")

wentwrongd serves TLS with --tls-cert/--tls-key, asks for client
certificates signed by --tls-client-ca, and checks tokens against
--tokens-file (docs/security.md).
"""

import dataclasses
import os

import grpc


@dataclasses.dataclass(frozen=True)
class Tls:
    """How the Client speaks TLS to the server.

    ca: the root certificate(s) the server's certificate must chain to (PEM:
      a file path, or the PEM itself as bytes); None: the system's roots.
    cert, key: the client's certificate chain and private key for mutual
      TLS (PEM paths or bytes); both or neither.
    server_name: the name the server's certificate must carry when it is
      not the target's host (e.g. connecting by IP address or through a
      proxy); None: the target's host.

    Files are read when the Client is made; a missing or unreadable file, or
    one that holds no PEM block, raises ValueError naming the field and
    the file.
    """

    ca: object = None
    cert: object = None
    key: object = None
    server_name: str = None

    def __post_init__(self):
        if (self.cert is None) != (self.key is None):
            given = "cert" if self.key is None else "key"
            raise ValueError("Tls.cert and Tls.key go together (mutual TLS "
                             "needs the certificate and its private key); "
                             f"got only {given}")
        if self.server_name is not None and (
                not isinstance(self.server_name, str) or not self.server_name):
            raise ValueError("Tls.server_name must be a non-empty string or "
                             f"None, got {self.server_name!r}")

    def credentials(self):
        """The grpc.ChannelCredentials, the files read now."""
        return grpc.ssl_channel_credentials(
            root_certificates=_pem("ca", self.ca),
            private_key=_pem("key", self.key),
            certificate_chain=_pem("cert", self.cert))

    def channel_options(self):
        """Channel arguments the TLS settings need."""
        if self.server_name is None:
            return []
        return [("grpc.ssl_target_name_override", self.server_name)]


def token_metadata(token):
    """The call metadata carrying `token`: (("authorization", "Bearer
    TOKEN"),), or () for None. Raises ValueError for a token that cannot be
    sent (empty, or with white space or control characters)."""
    if token is None:
        return ()
    if not isinstance(token, str) or not token:
        raise ValueError(f"token must be a non-empty string or None, got "
                         f"{type(token).__name__}"
                         f"{' (empty)' if token == '' else ''}")
    if any(c.isspace() or not c.isprintable() or not c.isascii()
           for c in token):
        raise ValueError("token holds white space, control or non-ASCII "
                         "characters (read it with .strip()?); a bearer "
                         "token is printable ASCII")
    return (("authorization", f"Bearer {token}"),)


def _pem(field, value):
    if value is None:
        return None
    if isinstance(value, (bytes, bytearray)):
        data, where = bytes(value), "the bytes given"
    elif isinstance(value, (str, os.PathLike)):
        where = f"file {os.fspath(value)!r}"
        try:
            with open(value, "rb") as f:
                data = f.read()
        except OSError as e:
            raise ValueError(f"Tls.{field}: cannot read {where}: "
                             f"{e.strerror or e}") from None
    else:
        raise ValueError(f"Tls.{field} must be a PEM file path or PEM bytes, "
                         f"got {type(value).__name__}")
    if b"-----BEGIN " not in data:
        raise ValueError(f"Tls.{field}: {where} holds no PEM block "
                         "(-----BEGIN ...)")
    return data
