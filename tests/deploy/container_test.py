"""The container without a container engine: the entrypoint's mapping of
WENTWRONG_* variables to flags and the health check, both run against the
real wentwrongd; the Dockerfile's steps (each RUN a script CI runs, the
runtime stage's user, ports, health check); and the runtime package list
(every library wentwrongd links comes from a package of
`install-deps.sh --runtime`)."""

import os
import re
import shlex
import subprocess
import tempfile
import unittest

import deploy_util as du

ENTRYPOINT = du.source("deploy", "container", "entrypoint.sh")
HEALTHCHECK = du.source("deploy", "container", "healthcheck.sh")
INSTALL_DEPS = du.source("scripts", "install-deps.sh")
GLX_WITHOUT_MESA = du.source("deploy", "container", "glx-without-mesa.sh")


def entrypoint_env(**variables):
    return du.clean_env(WENTWRONGD_BIN=du.binary("wentwrongd"), **variables)


class EntrypointTest(unittest.TestCase):
    def run_entrypoint(self, *args, **variables):
        return subprocess.run([ENTRYPOINT, *args], capture_output=True, text=True,
                              timeout=60, env=entrypoint_env(**variables))

    def test_variables_become_flags(self):
        server = du.Wentwrongd(command=[ENTRYPOINT], env=None)
        server._env = entrypoint_env(
            WENTWRONG_MODELS=du.MODELS, WENTWRONG_GRPC_ADDRESS="127.0.0.1:0",
            WENTWRONG_HTTP_ADDRESS="127.0.0.1:0", WENTWRONG_READY_FILE=server.ready_file,
            WENTWRONG_THREADS="2", WENTWRONG_REQUIRE_DETECTION="false",
            WENTWRONG_MAX_STEPS="100")
        # Started by the variables alone: the fixture's flags are replaced by none.
        server.default_flags = lambda: []
        with server:
            status, body = du.http_get(server.http_port, "/readyz")
            self.assertEqual((status, body), (200, "ready\n"))
            # ep004 has 124 steps: past WENTWRONG_MAX_STEPS, 24 are refused.
            replayed = du.replay(server.grpc_port,
                                 os.path.join(du.SAMPLE, "episodes", "ep004-dis-pick.jsonl"))
            self.assertEqual(replayed.returncode, 1, replayed.stdout + replayed.stderr)
            metrics = server.metrics()
            self.assertEqual(du.metric_sum(metrics, "wentwrong_requests_refused_total",
                                           code="RESOURCE_EXHAUSTED"), 24)
            self.assertEqual(du.metric_sum(metrics, "wentwrong_observations_total"), 100)
            self.assertEqual(server.stop(), 0, server.log())

    def test_a_bad_value_is_refused_naming_its_flag(self):
        ran = self.run_entrypoint(WENTWRONG_MAX_SESSIONS="0")
        self.assertEqual(ran.returncode, 2)
        self.assertIn("--max-sessions 0", ran.stderr)

    def test_arguments_come_after_the_variables(self):
        # The argument's good value wins over the variable's bad one ...
        ran = self.run_entrypoint("--max-sessions=5", "--help", WENTWRONG_MAX_SESSIONS="0")
        self.assertEqual(ran.returncode, 0, ran.stderr)
        # ... and the argument's bad value over the variable's good one.
        ran = self.run_entrypoint("--max-sessions=0", WENTWRONG_MAX_SESSIONS="5",
                                  WENTWRONG_GRPC_ADDRESS="127.0.0.1:0",
                                  WENTWRONG_HTTP_ADDRESS="127.0.0.1:0")
        self.assertEqual(ran.returncode, 2)
        self.assertIn("--max-sessions 0", ran.stderr)

    def test_no_variables_and_other_prefixes_pass(self):
        # Kubernetes' service variables for a Service "wentwrongd" start
        # with WENTWRONGD_, not WENTWRONG_: they are not flags and not refused.
        ran = self.run_entrypoint("--help", WENTWRONGD_SERVICE_HOST="10.0.0.1")
        self.assertEqual(ran.returncode, 0, ran.stderr)
        self.assertIn("--drain-timeout", ran.stdout)

    def test_an_unknown_variable_is_refused(self):
        ran = self.run_entrypoint(WENTWRONG_MAX_SESSION="5")
        self.assertEqual(ran.returncode, 2)
        self.assertIn("WENTWRONG_MAX_SESSION names no wentwrongd flag", ran.stderr)
        self.assertIn("WENTWRONG_MAX_SESSIONS", ran.stderr)


class HealthcheckTest(unittest.TestCase):
    def test_healthy_server_then_none(self):
        with du.Wentwrongd() as server:
            address = f"0.0.0.0:{server.http_port}"
            checked = subprocess.run([HEALTHCHECK], capture_output=True, text=True, timeout=30,
                                     env=du.clean_env(WENTWRONG_HTTP_ADDRESS=address))
            self.assertEqual(checked.returncode, 0, checked.stderr)
            self.assertEqual(server.stop(), 0)
        checked = subprocess.run([HEALTHCHECK], capture_output=True, text=True, timeout=30,
                                 env=du.clean_env(WENTWRONG_HTTP_ADDRESS=address))
        self.assertNotEqual(checked.returncode, 0)


def dockerfile_stages():
    """[(stage name, [(instruction, arguments)])] of the Dockerfile, with
    continued lines joined and comments dropped."""
    stages, logical = [], ""
    for line in du.read(du.source("Dockerfile")).splitlines():
        if line.strip().startswith("#") and not logical:
            continue
        logical += line.rstrip("\\").strip() + " "
        if line.endswith("\\"):
            continue
        if logical.strip():
            instruction, _, arguments = logical.strip().partition(" ")
            instruction = instruction.upper()
            if instruction == "FROM":
                stages.append((arguments.split()[-1], []))
            stages[-1][1].append((instruction, arguments.strip()))
        logical = ""
    return stages


def run_command(run):
    """The command of a RUN step's arguments, without its --mount options,
    the build stage's use of the extra-ca secret and environment
    assignments (VAR=value) before it."""
    words = shlex.split(run.replace("; ", " ; "))
    while words and words[0].startswith("--mount="):
        words.pop(0)
    if "fi" in words:
        words = words[words.index("fi") + 2:]
    while words and re.match(r"^[A-Z_]+=", words[0]):
        words.pop(0)
    return " ".join(words)


class DockerfileTest(unittest.TestCase):
    def setUp(self):
        self.stages = dict(dockerfile_stages())

    def test_stages_on_bookworm(self):
        self.assertEqual(list(self.stages), ["build", "runtime"])
        for name, steps in self.stages.items():
            self.assertTrue(steps[0][1].startswith("debian:bookworm"), name)

    def test_every_run_step_is_a_script_ci_runs(self):
        # What CI runs: .ci/run runs `make test`, which runs `make build`
        # (and so scripts/install-deps.sh); this test runs the runtime list.
        ci = du.read(du.source(".ci", "run"))
        self.assertIn("make test", ci)
        self.assertRegex(du.read(du.source("Makefile")), r"(?m)^test: build\b")
        allowed = ["scripts/install-deps.sh", "make build BUILD=build",
                   "/usr/local/lib/wentwrong/install-deps.sh --runtime",
                   "/usr/local/lib/wentwrong/glx-without-mesa.sh"]
        runs = [a for steps in self.stages.values() for i, a in steps if i == "RUN"]
        self.assertEqual(len(runs), 4)
        for run in runs:
            self.assertIn(run_command(run).split(" TARGETS=")[0], allowed, run)
        checked = subprocess.run([INSTALL_DEPS, "--runtime", "--check"], capture_output=True,
                                 text=True, timeout=60)
        self.assertEqual(checked.returncode, 0, checked.stdout + checked.stderr)
        # glx-without-mesa.sh makes its package (installing it is the image's).
        with tempfile.TemporaryDirectory() as scratch:
            deb = os.path.join(scratch, "stub.deb")
            made = subprocess.run([GLX_WITHOUT_MESA, "--deb", deb], capture_output=True,
                                  text=True, timeout=60)
            self.assertEqual(made.returncode, 0, made.stderr)
            fields = subprocess.run(["dpkg-deb", "--field", deb, "Package", "Provides"],
                                    capture_output=True, text=True, timeout=60).stdout
            self.assertEqual(fields.split(), ["Package:", "wentwrong-no-glx-vendor",
                                              "Provides:", "libglx-mesa0"])
            files = subprocess.run(["dpkg-deb", "--contents", deb], capture_output=True,
                                   text=True, timeout=60).stdout.splitlines()
            self.assertEqual(len(files), 1, files)  # no file, the folder ./ alone
            self.assertTrue(files[0].startswith("drwxr-xr-x root/root"), files)

    def test_build_stage_builds_only_the_image_and_keeps_no_certificate(self):
        runs = [a for i, a in self.stages["build"] if i == "RUN"]
        make = [run for run in runs if "make build" in run]
        self.assertEqual(len(make), 1, runs)
        command = run_command(make[0])
        # The server and the dashboard's assets; no test, benchmark or CLI.
        self.assertIn('TARGETS="wentwrongd dashboard"', make[0])
        self.assertIn("-DWENTWRONG_BUILD_TESTS=OFF", command)
        self.assertIn("-DWENTWRONG_ARCH=$WENTWRONG_ARCH", command)
        self.assertIn(("ARG", "WENTWRONG_ARCH=x86-64-v2"), self.stages["build"])
        # The extra CAs: a secret mounted for that step alone, no layer's.
        self.assertTrue(make[0].startswith("--mount=type=secret,id=extra-ca "), make[0])
        self.assertIn("NODE_EXTRA_CA_CERTS=/run/secrets/extra-ca", make[0])
        for name, steps in self.stages.items():
            for instruction, arguments in steps:
                if (instruction, arguments) != ("RUN", make[0]):
                    self.assertNotIn("extra-ca", arguments, f"{name}: {instruction}")
                    self.assertNotIn("ca-certificates", arguments, f"{name}: {instruction}")

    def test_runtime_stage(self):
        steps = self.stages["runtime"]
        values = {}
        for instruction, arguments in steps:
            values.setdefault(instruction, []).append(arguments)
        user = values["USER"][-1].split(":")[0]
        self.assertTrue(user.isdigit() and int(user) != 0, user)
        self.assertEqual(values["EXPOSE"], ["50051 8080"])
        self.assertIn("wentwrongd-healthcheck", values["HEALTHCHECK"][0])
        self.assertIn("wentwrongd-entrypoint", values["ENTRYPOINT"][0])
        usage = subprocess.run([du.binary("wentwrongd"), "--help"], capture_output=True,
                               text=True, timeout=30, env=du.clean_env()).stdout
        env = " ".join(values["ENV"])
        for variable in re.findall(r"(WENTWRONG_[A-Z_]+)=", env):
            if variable == "WENTWRONG_DASHBOARD_DIR" and not os.path.isdir(
                    du.source("dashboard")):
                continue  # the dashboard's sources (and flag) are not in this tree yet
            flag = "--" + variable[len("WENTWRONG_"):].lower().replace("_", "-")
            self.assertIn(f"  {flag} ", usage, variable)

    def test_copied_files_exist(self):
        ignored = du.read(du.source(".dockerignore")).split()
        unbuilt = []
        for name, steps in self.stages.items():
            for instruction, arguments in steps:
                if instruction != "COPY":
                    continue
                words = shlex.split(arguments)
                from_build = any(w.startswith("--from=") for w in words)
                sources = [w for w in words if not w.startswith("--")][:-1]
                for source in sources:
                    if source == ".":
                        continue
                    if from_build:
                        # /src/build/X of the build stage is X of a build tree.
                        relative = os.path.relpath(source, "/src/build")
                        self.assertFalse(relative.startswith(".."), source)
                        if relative == "dashboard" and not os.path.isdir(
                                os.path.join(du.BUILD_DIR, relative)):
                            # Made by the dashboard's npm build, which a
                            # build of only some targets leaves out.
                            unbuilt.append(source)
                            continue
                        self.assertTrue(os.path.exists(os.path.join(du.BUILD_DIR, relative)),
                                        f"{name}: COPY {source}: not made by the build")
                    else:
                        self.assertTrue(os.path.exists(du.source(source)), f"{name}: {source}")
                        self.assertNotIn(source.split("/")[0], ignored, source)
        if unbuilt:
            self.skipTest(f"not in this build tree: {unbuilt}")


def packages_of(libraries):
    """{library: Debian package holding it, or None} for paths ldd printed.
    With /lib merged into /usr/lib, dpkg knows a file by one of the two
    names, so both are asked (in one dpkg -S: it reads its lists once)."""
    names = {}
    for library in libraries:
        for path in {library, os.path.realpath(library)}:
            names[path] = library
            if path.startswith("/usr/lib/"):
                names[path[len("/usr"):]] = library
            elif path.startswith("/lib/"):
                names["/usr" + path] = library
    found = subprocess.run(["dpkg", "-S", *names], capture_output=True, text=True,
                           timeout=120).stdout
    packages = {library: None for library in libraries}
    for line in found.splitlines():
        package, _, path = line.partition(": ")
        if path in names:
            packages[names[path]] = package.split(":")[0]
    return packages


def installed_closure(roots):
    """The installed packages `roots` depend on (Depends, Pre-Depends; any
    installed alternative; virtual packages through Provides), roots
    included."""
    table = subprocess.run(
        ["dpkg-query", "-W", "-f", "${db:Status-Abbrev}\t${Package}\t${Provides}\t"
         "${Depends}, ${Pre-Depends}\n"], capture_output=True, text=True, timeout=60,
        check=True).stdout
    depends, providers = {}, {}

    def names(field):
        return [re.split(r"[\s(:]", alternative.strip())[0]
                for alternative in re.split(r"[,|]", field) if alternative.strip()]

    for line in table.splitlines():
        status, package, provides, deps = line.split("\t")
        if not status.startswith("ii"):
            continue
        depends[package] = names(deps)
        for virtual in names(provides) + [package]:
            providers.setdefault(virtual, []).append(package)
    seen, todo = set(), list(roots)
    while todo:
        for package in providers.get(todo.pop(), []):
            if package not in seen:
                seen.add(package)
                todo.extend(depends.get(package, []))
    return seen


class RuntimePackagesTest(unittest.TestCase):
    def test_every_linked_library_is_in_the_runtime_list(self):
        listed = subprocess.run([INSTALL_DEPS, "--runtime", "--list"], capture_output=True,
                                text=True, timeout=30, check=True).stdout.split()
        self.assertIn("curl", listed)  # the health check's tool
        program = du.binary("wentwrongd")
        ldd = subprocess.run(["ldd", program], capture_output=True, text=True, timeout=30,
                             check=True).stdout
        libraries = dict(re.findall(r"^\s*(\S+) => (/\S+)", ldd, re.M))
        needed = re.findall(r"\(NEEDED\)\s+Shared library: \[(\S+)\]",
                            subprocess.run(["readelf", "-d", program], capture_output=True,
                                           text=True, timeout=30, check=True).stdout)
        self.assertGreater(len(needed), 5, ldd)
        packages = packages_of(list(libraries.values()))
        for library, package in packages.items():
            self.assertIsNotNone(package, f"{library}: in no Debian package")
        # What wentwrongd links itself comes from a listed package ...
        unlisted = {packages[libraries[n]] for n in needed if packages[libraries[n]] not in listed}
        self.assertFalse(unlisted, "add to runtime_packages in scripts/install-deps.sh: "
                         + " ".join(sorted(unlisted)))
        # ... and what those link, from the packages apt installs with them.
        closure = installed_closure(listed)
        outside = {library: package for library, package in packages.items()
                   if package not in closure}
        self.assertFalse(outside, f"libraries from packages the runtime list does not bring: "
                         f"{outside}")


if __name__ == "__main__":
    unittest.main()
