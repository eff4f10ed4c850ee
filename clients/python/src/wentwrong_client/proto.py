"""The generated messages and stubs of proto/wentwrong/v1 (package
`wentwrong.v1`, made at build time by build_stubs.py), re-exported:
`from wentwrong_client.proto import service_pb2`.
"""

try:
    from wentwrong.v1 import dataset_pb2  # noqa: F401
    from wentwrong.v1 import observation_pb2  # noqa: F401
    from wentwrong.v1 import raw_pb2  # noqa: F401
    from wentwrong.v1 import service_pb2  # noqa: F401
    from wentwrong.v1 import service_pb2_grpc  # noqa: F401
except ImportError as e:  # pragma: no cover - depends on the install
    raise ImportError(
        "wentwrong_client: the generated stubs (package wentwrong.v1) are "
        f"missing or broken ({e}); install the package (pip install "
        "--no-build-isolation clients/python) or generate them with "
        "clients/python/build_stubs.py --out DIR and put DIR on PYTHONPATH"
    ) from e
