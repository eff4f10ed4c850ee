# wentwrongd in a container: make image (scripts/image.sh, podman or docker).
# docs/deployment.md says how to run it and which variables it reads.
#
# Every RUN step is a script that CI runs too (tests/deploy/container_test.py
# checks that): the build stage installs the build's Debian packages and
# builds as `make test` does, only the targets the image needs; the runtime
# stage installs only the libraries wentwrongd links (scripts/
# install-deps.sh --runtime, checked against ldd by the same test), without
# Mesa (deploy/container/glx-without-mesa.sh).

FROM debian:bookworm AS build
WORKDIR /src
# The dependency layer first, so that a change of the sources reuses it.
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN scripts/install-deps.sh
# Only what the build reads (no tests, benchmarks, docs, data or deploy/),
# so that a change elsewhere reuses the compiled layer.
COPY CMakeLists.txt Makefile ./
COPY cmake cmake
COPY proto proto
COPY engine engine
COPY sim sim
COPY service service
COPY clients clients
COPY dashboard dashboard
# The build's -march: a baseline any x86-64 machine of the last decade runs
# (docs/deployment.md, "Portable binaries"), not the build machine's CPU.
ARG WENTWRONG_ARCH=x86-64-v2
# wentwrongd in build/bin/ and the dashboard's assets in build/dashboard/,
# nothing else: no tests, no benchmarks, no CLI (make build as in `make
# test`, with these targets and options). No compile cache: nothing reuses
# it. npm ci fetches over HTTPS: behind a TLS-inspecting proxy it trusts
# the build machine's extra CA certificates, which `make image` passes as
# the secret "extra-ca" (a PEM bundle, empty when there are none), mounted
# for this step only and kept by no layer.
RUN --mount=type=secret,id=extra-ca \
    if [ -s /run/secrets/extra-ca ]; then export NODE_EXTRA_CA_CERTS=/run/secrets/extra-ca; fi; \
    CCACHE_DISABLE=1 make build BUILD=build TARGETS="wentwrongd dashboard" \
      CMAKE_FLAGS="-DWENTWRONG_BUILD_TESTS=OFF -DWENTWRONG_ARCH=$WENTWRONG_ARCH"

FROM debian:bookworm AS runtime
COPY scripts/install-deps.sh /usr/local/lib/wentwrong/install-deps.sh
COPY deploy/container/glx-without-mesa.sh /usr/local/lib/wentwrong/glx-without-mesa.sh
RUN /usr/local/lib/wentwrong/glx-without-mesa.sh
RUN /usr/local/lib/wentwrong/install-deps.sh --runtime
COPY deploy/container/entrypoint.sh /usr/local/bin/wentwrongd-entrypoint
COPY deploy/container/healthcheck.sh /usr/local/bin/wentwrongd-healthcheck
COPY --from=build /src/build/bin/wentwrongd /usr/local/bin/wentwrongd
COPY models /opt/wentwrong/models
COPY --from=build /src/build/dashboard /opt/wentwrong/dashboard
# Defaults of the flags that differ in the container; any WENTWRONG_<FLAG>
# set at run time, or a flag given as an argument, overrides them.
ENV WENTWRONG_MODELS=/opt/wentwrong/models \
    WENTWRONG_DASHBOARD_DIR=/opt/wentwrong/dashboard
# Not root: a fixed uid without a home, that owns nothing in the image.
USER 65532:65532
EXPOSE 50051 8080
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
  CMD ["/usr/local/bin/wentwrongd-healthcheck"]
ENTRYPOINT ["/usr/local/bin/wentwrongd-entrypoint"]
# The source tree it was built from (make image: git's tree of HEAD, with
# "-dirty" for uncommitted changes); tests/deploy/image_test.py runs the
# image only when it was built from the tree under test. Last, so that a
# new value changes no other layer.
ARG WENTWRONG_SOURCE=unknown
LABEL org.wentwrong.source=$WENTWRONG_SOURCE
