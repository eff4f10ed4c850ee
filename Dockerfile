# wentwrongd in a container: docker build -t wentwrongd .
# docs/deployment.md says how to run it and which variables it reads.
#
# Every RUN step is a script that CI runs too (tests/deploy/container_test.py
# checks that): the build stage installs the build's Debian packages and
# builds exactly as `make test` does; the runtime stage installs only the
# libraries wentwrongd links (scripts/install-deps.sh --runtime, checked
# against ldd by the same test).

FROM debian:bookworm AS build
WORKDIR /src
# The dependency layer first, so that a change of the sources reuses it.
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN scripts/install-deps.sh
COPY . .
# Binaries in build/bin/, the dashboard's assets in build/dashboard/.
RUN make build BUILD=build

FROM debian:bookworm AS runtime
COPY scripts/install-deps.sh /usr/local/lib/wentwrong/install-deps.sh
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
