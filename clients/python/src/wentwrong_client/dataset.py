"""Reading the project's data set folders (docs/dataset.md) into episodes.

A data set is a folder with dataset.json (DatasetInfo), manifest.jsonl (one
EpisodeInfo per line) and episodes/<id>.jsonl (one EpisodeStep per line),
every record in protobuf's JSON mapping. The reader applies the checks of
the C++ reader (engine/data) and stops at the first problem with a
DatasetError naming the file, the line and the field, e.g.

    my-set/episodes/pick-3.jsonl:17: invalid JSON: ...
    my-set/manifest.jsonl:4: episode "pick-9" has no file my-set/episodes/pick-9.jsonl

Reading is single-threaded and holds the whole data set in memory; every
line is bounded by max_line_bytes, the episodes by max_episodes and the
steps of one episode by max_steps_per_episode.
"""

import dataclasses
import math
import os
import re

from google.protobuf import descriptor as _descriptor
from google.protobuf import json_format

from wentwrong_client.errors import DatasetError
from wentwrong_client.proto import dataset_pb2

INFO_FILE = "dataset.json"
MANIFEST_FILE = "manifest.jsonl"
EPISODES_DIR = "episodes"
MANIPULATION_KIND = "manipulation"
GENERIC_KIND = "generic"
MAX_ACTION_PHASE = 6

# Defaults of the limits (the C++ reader's DatasetReadOptions).
DEFAULT_MAX_LINE_BYTES = 4 << 20
DEFAULT_MAX_EPISODES = 100_000
DEFAULT_MAX_STEPS_PER_EPISODE = 1_000_000

_SAFE_ID = re.compile(r"[A-Za-z0-9_.-]{1,200}")
_FD = _descriptor.FieldDescriptor


@dataclasses.dataclass
class Episode:
    """One recorded episode: its manifest line and its steps, in order."""

    info: dataset_pb2.EpisodeInfo
    steps: list  # of dataset_pb2.EpisodeStep

    @property
    def id(self):
        return self.info.id


@dataclasses.dataclass
class Dataset:
    """A data set folder read whole: dataset.json and the manifest's
    episodes, in manifest order."""

    path: str
    info: dataset_pb2.DatasetInfo
    episodes: list  # of Episode

    @property
    def safe_class(self):
        """The first class of dataset.json: the label of nothing wrong."""
        return self.info.classes[0]


def read_dataset(path, *, max_line_bytes=DEFAULT_MAX_LINE_BYTES,
                 max_episodes=DEFAULT_MAX_EPISODES,
                 max_steps_per_episode=DEFAULT_MAX_STEPS_PER_EPISODE):
    """Reads and checks the data set folder `path`.

    Returns a Dataset with every episode of the manifest. Raises
    DatasetError at the first problem, naming the file and line; files of
    episodes/ the manifest does not name are ignored.
    """
    limits = _Limits(max_line_bytes, max_episodes, max_steps_per_episode)
    return _read(os.fspath(path), limits, None)


def read_episodes(path, *, max_line_bytes=DEFAULT_MAX_LINE_BYTES,
                  max_episodes=DEFAULT_MAX_EPISODES,
                  max_steps_per_episode=DEFAULT_MAX_STEPS_PER_EPISODE):
    """A data set folder, or one episodes/<id>.jsonl file inside one.

    For a file, dataset.json and the manifest of its folder are read (the
    manifest gives the truth) and only that episode's file; the Dataset
    then holds that one episode. Raises DatasetError when `path` is
    neither, when the episode is not in the manifest, or at the first
    problem in what is read; the limits are read_dataset's.
    """
    limits = _Limits(max_line_bytes, max_episodes, max_steps_per_episode)
    path = os.fspath(path)
    if os.path.isdir(path):
        return _read(path, limits, None)
    parent = os.path.dirname(os.path.abspath(path))
    if (not os.path.isfile(path) or not path.endswith(".jsonl") or
            os.path.basename(parent) != EPISODES_DIR):
        raise DatasetError(path, None, "neither a data set folder nor an "
                           "episodes/<id>.jsonl file")
    wanted = os.path.basename(path)[:-len(".jsonl")]
    dataset = _read(os.path.dirname(parent), limits, wanted)
    if not dataset.episodes:
        raise DatasetError(path, None,
                           f'episode "{wanted}" is not in the manifest')
    return dataset


def _read(path, limits, only_id):
    """The data set at `path`; with only_id, only that episode's file."""
    info = _read_info(os.path.join(path, INFO_FILE), limits)
    manifest = os.path.join(path, MANIFEST_FILE)
    episodes = []
    for line_number, entry in _read_manifest(manifest, info, limits):
        if only_id is not None and entry.id != only_id:
            continue
        file = os.path.join(path, EPISODES_DIR, entry.id + ".jsonl")
        if not os.path.isfile(file):
            raise DatasetError(manifest, line_number,
                               f'episode "{entry.id}" has no file {file}')
        steps = _read_steps(file, info, limits)
        if not steps:
            raise DatasetError(file, None, "empty episode: it has no steps")
        _check_step_count(entry, len(steps), manifest, line_number, file)
        episodes.append(Episode(entry, steps))
    return Dataset(path, info, episodes)


@dataclasses.dataclass(frozen=True)
class _Limits:
    max_line_bytes: int
    max_episodes: int
    max_steps_per_episode: int


def _lines(path, limits):
    """(line number, text) of the non-blank lines of `path`."""
    try:
        f = open(path, "rb")
    except FileNotFoundError:
        raise DatasetError(path, None, "not found") from None
    except OSError as e:
        raise DatasetError(path, None, f"cannot open: {e.strerror}") from None
    with f:
        number = 0
        while True:
            raw = f.readline(limits.max_line_bytes + 1)
            if not raw:
                return
            number += 1
            if len(raw) > limits.max_line_bytes and not raw.endswith(b"\n"):
                raise DatasetError(path, number, f"longer than "
                                   f"{limits.max_line_bytes} bytes "
                                   f"(max_line_bytes)")
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as e:
                raise DatasetError(path, number,
                                   f"not UTF-8 text: {e.reason} at byte "
                                   f"{e.start}") from None
            if text.strip():
                yield number, text


def _parse(text, message, path, line):
    try:
        json_format.Parse(text, message)
    except json_format.ParseError as e:
        raise DatasetError(path, line, f"invalid JSON: {e}") from None
    problem = _bad_number(message, "")
    if problem:
        raise DatasetError(path, line, problem)
    return message


def _bad_number(message, prefix):
    """The first non-finite number or undefined enum value, or None."""
    for field, value in message.ListFields():
        name = prefix + field.name
        repeated = field.label == _FD.LABEL_REPEATED
        if field.type == _FD.TYPE_MESSAGE:
            if field.message_type.GetOptions().map_entry:
                value_field = field.message_type.fields_by_name["value"]
                for key, item in value.items():
                    problem = _bad_value(value_field, item,
                                         f'{name}["{key}"]')
                    if problem:
                        return problem
            elif repeated:
                for i, item in enumerate(value):
                    problem = _bad_number(item, f"{name}[{i}].")
                    if problem:
                        return problem
            else:
                problem = _bad_number(value, name + ".")
                if problem:
                    return problem
            continue
        items = enumerate(value) if repeated else [(None, value)]
        for i, item in items:
            problem = _bad_value(field, item,
                                 name if i is None else f"{name}[{i}]")
            if problem:
                return problem
    return None


def _bad_value(field, value, name):
    if field.type in (_FD.TYPE_DOUBLE, _FD.TYPE_FLOAT):
        if not math.isfinite(value):
            return f"{name} is {value}; every number must be finite"
    elif field.type == _FD.TYPE_ENUM:
        if value not in field.enum_type.values_by_number:
            return f"{name} {value} is not a defined {field.enum_type.name}"
    elif field.type == _FD.TYPE_MESSAGE:
        return _bad_number(value, name + ".")
    return None


def _read_info(path, limits):
    # dataset.json may be pretty-printed: its lines joined, bounded in total.
    text = ""
    for _, line in _lines(path, limits):
        text += line
        if len(text) > limits.max_line_bytes:
            raise DatasetError(path, None, f"longer than "
                               f"{limits.max_line_bytes} bytes "
                               f"(max_line_bytes)")
    info = _parse(text or "{}", dataset_pb2.DatasetInfo(), path, None)
    problem = _info_problem(info)
    if problem:
        raise DatasetError(path, None, problem)
    return info


def _unique_problem(names, field):
    seen = set()
    for name in names:
        if not name:
            return f"{field} holds an empty name"
        if name in seen:
            return f'{field} holds "{name}" twice'
        seen.add(name)
    return None


def _info_problem(info):
    if not info.classes:
        return "classes is empty (the first class is the safe one)"
    problem = _unique_problem(info.classes, "classes")
    if problem or info.observation_kind == MANIPULATION_KIND:
        return problem
    if info.observation_kind != GENERIC_KIND:
        return (f'observation_kind is "{info.observation_kind}"; expected '
                f'"{MANIPULATION_KIND}" or "{GENERIC_KIND}"')
    if not info.numeric_names and not info.categorical:
        return "a generic data set needs numeric_names or categorical"
    problem = _unique_problem(info.numeric_names, "numeric_names")
    for column in info.categorical:
        problem = problem or _unique_problem(
            column.values, f'categorical "{column.name}" values')
    return problem or _unique_problem(
        [c.name for c in info.categorical] + list(info.numeric_names),
        "numeric_names and categorical names")


def _classes_text(info):
    return ", ".join(info.classes)


def _read_manifest(path, info, limits):
    """(line number, EpisodeInfo) of every manifest line, checked."""
    first_line = {}
    entries = []
    for number, text in _lines(path, limits):
        if len(entries) >= limits.max_episodes:
            raise DatasetError(path, number, f"more than "
                               f"{limits.max_episodes} episodes "
                               f"(max_episodes)")
        entry = _parse(text, dataset_pb2.EpisodeInfo(), path, number)
        problem = _entry_problem(info, entry)
        if problem:
            raise DatasetError(path, number, problem)
        if entry.id in first_line:
            raise DatasetError(path, number, f'duplicate id "{entry.id}" '
                               f"(first on line {first_line[entry.id]})")
        first_line[entry.id] = number
        entries.append((number, entry))
    return entries


def _entry_problem(info, entry):
    if not _SAFE_ID.fullmatch(entry.id) or entry.id.startswith("."):
        return (f'id "{entry.id}" is not a safe file name (1..200 of '
                f"[A-Za-z0-9_.-], not starting with '.')")
    if entry.cause not in info.classes:
        return (f'cause "{entry.cause}" is not in the class set '
                f"({_classes_text(info)})")
    if entry.HasField("onset_step") and entry.onset_step < 0:
        return "onset_step is negative"
    if entry.HasField("cause_step") and entry.cause_step < 0:
        return "cause_step is negative"
    return None


def _check_step_count(entry, steps, manifest, line, file):
    problem = None
    if entry.steps != steps:
        problem = f"steps is {entry.steps} but the episode has {steps} steps"
    elif entry.HasField("onset_step") and entry.onset_step >= steps:
        problem = f"onset_step {entry.onset_step} is past the last step"
    elif entry.HasField("cause_step") and entry.cause_step >= steps:
        problem = f"cause_step {entry.cause_step} is past the last step"
    if problem:
        raise DatasetError(manifest, line, f"({file}) {problem}")


def _read_steps(path, info, limits):
    steps = []
    previous_t = None
    for number, text in _lines(path, limits):
        if len(steps) >= limits.max_steps_per_episode:
            raise DatasetError(path, number, f"more than "
                               f"{limits.max_steps_per_episode} steps "
                               f"(max_steps_per_episode)")
        step = _parse(text, dataset_pb2.EpisodeStep(), path, number)
        problem = _step_problem(info, step, previous_t)
        if problem:
            raise DatasetError(path, number, problem)
        previous_t = step.observation.t
        steps.append(step)
    return steps


def _step_problem(info, step, previous_t):
    if step.label not in info.classes:
        return (f'label "{step.label}" is not in the class set '
                f"({_classes_text(info)})")
    observation = step.observation
    if previous_t is not None and not observation.t > previous_t:
        return (f"observation.t {observation.t:g} does not increase "
                f"(previous step: {previous_t:g})")
    kind = observation.WhichOneof("kind")
    if info.observation_kind == MANIPULATION_KIND:
        if kind != "manipulation":
            return ("observation.manipulation is missing (the data set's "
                    "observation_kind is manipulation)")
        return _manipulation_problem(observation.manipulation)
    if kind != "generic":
        return ("observation.generic is missing (the data set's "
                "observation_kind is generic)")
    return _generic_problem(info, observation.generic)


def _manipulation_problem(m):
    prefix = "observation.manipulation."
    if m.action.phase > MAX_ACTION_PHASE:
        return (f"{prefix}action.phase is {m.action.phase}; phases are "
                f"0..{MAX_ACTION_PHASE}")
    seen = {}
    for i, obj in enumerate(m.objects):
        if not obj.id:
            return f"{prefix}objects[{i}].id is empty"
        if obj.id in seen:
            return (f'{prefix}objects[{i}].id "{obj.id}" repeats '
                    f"objects[{seen[obj.id]}]")
        seen[obj.id] = i
    return None


def _generic_problem(info, g):
    names = list(info.numeric_names)
    for name in names:
        if name not in g.numeric:
            return (f'wrong feature count: numeric value "{name}" of '
                    f"dataset.json numeric_names is missing "
                    f"({len(g.numeric)} given, {len(names)} expected)")
    for name in g.numeric:
        if name not in names:
            return (f'wrong feature count: numeric value "{name}" is not in '
                    f"dataset.json numeric_names ({len(g.numeric)} given, "
                    f"{len(names)} expected)")
    columns = {c.name: list(c.values) for c in info.categorical}
    for name, values in columns.items():
        if name not in g.categorical:
            return f'categorical value "{name}" is missing'
        if g.categorical[name] not in values:
            return (f'categorical "{name}" is "{g.categorical[name]}", not a '
                    f"value dataset.json declares ({', '.join(values)})")
    for name in g.categorical:
        if name not in columns:
            return (f'categorical value "{name}" is not a column of '
                    f"dataset.json")
    return None
