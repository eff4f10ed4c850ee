"""Python client of wentwrongd: stream robot manipulation episodes and read
what went wrong, and when (docs/clients.md, "The Python client").

    from wentwrong_client import Client, read_episodes
    dataset = read_episodes("data/sample")
    with Client("127.0.0.1:50051") as client:
        answers = client.run_episode(dataset.episodes[0], plan_events=True)
        print(answers.final_identification.cause)

Replicas, retries and resumed streams: Client(["host-a:50051",
"host-b:50051"], retry=RetryPolicy(...)); TLS and tokens: Client(...,
tls=Tls(ca=..., cert=..., key=...), token=...).

The generated messages are in `wentwrong.v1` (also as
`wentwrong_client.proto.service_pb2` and its neighbours).
"""

from wentwrong_client.client import Client
from wentwrong_client.client import DEFAULT_MAX_RECEIVE_MESSAGE_BYTES
from wentwrong_client.client import EpisodeAnswers
from wentwrong_client.dataset import Dataset
from wentwrong_client.dataset import Episode
from wentwrong_client.dataset import read_dataset
from wentwrong_client.dataset import read_episodes
from wentwrong_client.episode_requests import episode_requests
from wentwrong_client.episode_requests import identify_request
from wentwrong_client.episode_requests import identify_request_from
from wentwrong_client.episode_requests import plan_events_between
from wentwrong_client.errors import DatasetError
from wentwrong_client.errors import RequestRefusedError
from wentwrong_client.errors import ServerError
from wentwrong_client.errors import StreamError
from wentwrong_client.errors import WentwrongError
from wentwrong_client.resilient_stream import EpisodeStream
from wentwrong_client.retry import NO_RETRY
from wentwrong_client.retry import AttemptFailure
from wentwrong_client.retry import RetryPolicy
from wentwrong_client.security import Tls

__version__ = "0.1.0"

__all__ = [
    "AttemptFailure", "Client", "DEFAULT_MAX_RECEIVE_MESSAGE_BYTES",
    "Dataset", "DatasetError", "Episode", "EpisodeAnswers", "EpisodeStream",
    "NO_RETRY", "RequestRefusedError", "RetryPolicy", "ServerError",
    "StreamError", "Tls", "WentwrongError", "episode_requests",
    "identify_request", "identify_request_from", "plan_events_between",
    "read_dataset", "read_episodes",
]
