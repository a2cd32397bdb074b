"""The rosbag2 MCAP format: constants, errors, QoS profiles, metadata YAML and message types."""

from __future__ import annotations

import functools
import importlib
import json
import operator
import os
import re
import sys
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import yaml
from mcap.writer import LIBRARY_IDENTIFIER


PathLike = Union[str, 'os.PathLike[str]']

#: Suffix of the directory a bag is written into until it is closed.
PARTIAL_SUFFIX = '.partial'

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
LIBRARY = f'flexarm_payload.bag; {LIBRARY_IDENTIFIER}'

MCAP_MAGIC = b'\x89MCAP0\r\n'
FOOTER_LEN = 1 + 8 + 8 + 8 + 4  # opcode, record length, summary_start, summary_offset_start, crc
INT64_MAX = 2**63 - 1
# RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec).
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}


class BagError(ValueError):
    """A bag is missing, unfinished, truncated or corrupt.

    ``str(err)`` is ``"<path>: <reason>"``; both are also attributes.
    """

    def __init__(self, path: Optional[PathLike], reason: str):
        self.path = None if path is None else str(path)
        self.reason = reason
        super().__init__(reason if path is None else f'{path}: {reason}')


class UnfinishedBagError(BagError):
    """The bag was never closed (``<name>.partial/``, or no ``metadata.yaml``)."""


# --------------------------------------------------------------------------- QoS

_QOS_ENUMS = {
    'history': {'unknown', 'system_default', 'keep_last', 'keep_all'},
    'reliability': {'unknown', 'system_default', 'reliable', 'best_effort', 'best_available'},
    'durability': {'unknown', 'system_default', 'transient_local', 'volatile', 'best_available'},
    'liveliness': {'unknown', 'system_default', 'automatic', 'manual_by_topic', 'best_available'},
}
_QOS_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_QOS_PRESETS = {
    'reliable': {},
    'best_effort': {'reliability': 'best_effort'},
    'transient_local': {'durability': 'transient_local'},
}


def qos_profile(qos: Union[str, Mapping[str, Any]]) -> Dict[str, Any]:
    """One offered QoS profile in rosbag2 v9 form (what Jazzy's recorder stores)."""
    # Field order and the 'unknown' history / depth 0 / infinite durations match
    # what `ros2 bag record` writes for a publisher seen through the graph.
    prof: Dict[str, Any] = {
        'history': 'unknown',
        'depth': 0,
        'reliability': 'reliable',
        'durability': 'volatile',
        'deadline': dict(_INFINITE),
        'lifespan': dict(_INFINITE),
        'liveliness': 'automatic',
        'liveliness_lease_duration': dict(_INFINITE),
        'avoid_ros_namespace_conventions': False,
    }
    if isinstance(qos, str):
        if qos not in _QOS_PRESETS:
            raise ValueError(f'unknown qos preset {qos!r}; use one of {sorted(_QOS_PRESETS)} '
                             'or a dict of profile fields')
        overrides: Mapping[str, Any] = _QOS_PRESETS[qos]
    elif isinstance(qos, Mapping):
        overrides = qos
    else:
        raise TypeError(f'qos must be a preset name or a dict, not {type(qos).__name__}')
    for key, value in overrides.items():
        if key not in prof:
            raise ValueError(f'unknown QoS field {key!r}; fields are {list(prof)}')
        if key in _QOS_ENUMS:
            if value not in _QOS_ENUMS[key]:
                raise ValueError(f'QoS {key}={value!r}; expected one of {sorted(_QOS_ENUMS[key])}')
        elif key in _QOS_DURATIONS:
            if not (isinstance(value, Mapping) and set(value) == {'sec', 'nsec'}):
                raise ValueError(f'QoS {key} must be {{"sec": int, "nsec": int}}, not {value!r}')
            value = {'sec': operator.index(value['sec']), 'nsec': operator.index(value['nsec'])}
        elif key == 'depth':
            value = operator.index(value)
        else:
            value = bool(value)
        prof[key] = value
    return prof


# ------------------------------------------------------------- YAML like rosbag2


class _YamlDumper(yaml.SafeDumper):
    """Indents block sequences inside mappings, as yaml-cpp (rosbag2) does."""

    def increase_indent(self, flow: bool = False, indentless: bool = False):
        return super().increase_indent(flow, False)


def dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_YamlDumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1000)


# ------------------------------------------------ message types and definitions

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# Same field-type pattern rosbag2's LocalMessageDefinitionSource uses.
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_RE = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


def _split_type(msg_type: str) -> Tuple[str, str, str]:
    m = _TYPE_RE.match(msg_type) if isinstance(msg_type, str) else None
    if not m:
        raise ValueError(f'bad message type {msg_type!r}; expected "pkg/msg/Type"')
    return m.group(1), m.group(2) or 'msg', m.group(3)


def normalize_type(msg_type: str) -> str:
    pkg, ns, name = _split_type(msg_type)
    return f'{pkg}/{ns}/{name}'


def _share_dirs() -> List[Path]:
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    dirs = [Path(p) / 'share' for p in prefixes if p]
    for prefix in (sys.prefix, sys.base_prefix, '/opt/ros/jazzy'):
        d = Path(prefix) / 'share'
        if d not in dirs:
            dirs.append(d)
    return dirs


def _interface_file(msg_type: str, ext: str) -> Optional[Path]:
    pkg, ns, name = _split_type(msg_type)
    for share in _share_dirs():
        f = share / pkg / ns / f'{name}.{ext}'
        if f.is_file():
            return f
    return None


@functools.lru_cache(maxsize=None)
def _local_definition(msg_type: str) -> Optional[str]:
    """Concatenated .msg text exactly as rosbag2 builds it, or None if a file is missing."""
    seen: set = set()

    def expand(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'message definition of {msg_type} nests too deep')
        f = _interface_file(type_name, 'msg')
        if f is None:
            raise FileNotFoundError(type_name)
        text = f.read_text(encoding='utf-8')
        pkg = _split_type(type_name)[0]
        deps = set()
        for m in _MSG_FIELD_TYPE_RE.finditer(text):
            t = m.group(1)
            if t not in _PRIMITIVES:
                deps.add(t if '/' in t else f'{pkg}/{t}')
        out = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + '=' * 80 + f'\nMSG: {dep}\n' + expand(dep, depth - 1)
        return out

    try:
        return expand(msg_type, 50)
    except (FileNotFoundError, ValueError, OSError):
        return None


@functools.lru_cache(maxsize=None)
def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _ensure_in_typestore(msg_type: str, definition: Optional[str]) -> bool:
    ts = _typestore()
    if msg_type in ts.types:
        return True
    if definition is None:
        return False
    from rosbags.typesys import get_types_from_msg
    try:
        ts.register(get_types_from_msg(definition, msg_type))
    except Exception:  # noqa: BLE001 - an unparsable definition just disables the fallback
        return False
    return msg_type in ts.types


@functools.lru_cache(maxsize=None)
def type_info(msg_type: str) -> Tuple[str, str, bool]:
    """(schema text, RIHS01 type hash, rosbags can re-encode it) for a message type."""
    definition = _local_definition(msg_type)
    known = _ensure_in_typestore(msg_type, definition)
    if definition is None:
        if not known:
            raise ValueError(f'unknown message type {msg_type!r}: no .msg file under '
                             f'{[str(d) for d in _share_dirs()]} and not in rosbags\' '
                             'ros2_jazzy typestore')
        definition = _typestore().generate_msgdef(msg_type, ros_version=2)[0]
    type_hash = ''
    jf = _interface_file(msg_type, 'json')
    if jf is not None:
        try:
            for entry in json.loads(jf.read_text(encoding='utf-8')).get('type_hashes', []):
                if entry.get('type_name') == msg_type:
                    type_hash = entry['hash_string']
                    break
        except (ValueError, KeyError, OSError):
            type_hash = ''
    # Re-encode with rosbags only if its definition is the installed one (same RIHS01).
    canonical = known and (not type_hash or _typestore().hash_rihs01(msg_type) == type_hash)
    if not type_hash and known:
        type_hash = _typestore().hash_rihs01(msg_type)
    return definition, type_hash, canonical


#: the ament resource type under which every installed interface package lists its interfaces
INTERFACES_RESOURCE = 'rosidl_interfaces'


def _interfaces(pkg: str) -> Optional[frozenset]:
    """The interface files (``msg/Clock.msg`` ...) that the ament index lists for ``pkg``."""
    for share in _share_dirs():
        f = share / 'ament_index' / 'resource_index' / INTERFACES_RESOURCE / pkg
        if f.is_file():
            return frozenset(f.read_text(encoding='utf-8').split())
    return None


@functools.lru_cache(maxsize=None)
def message_class(msg_type: str):
    """The rclpy class of an installed message type; never imports anything else.

    Allow-list: ``pkg/msg/Name`` is imported only if the ament index (``share/ament_index`` of
    the prefixes in ``AMENT_PREFIX_PATH``, this Python's prefix and ``/opt/ros/jazzy``) lists
    ``msg/Name.msg`` or ``msg/Name.idl`` for ``pkg`` under the ``rosidl_interfaces`` resource
    type, as every installed interface package does.  Anything else (``this/msg/Zen``,
    ``os/msg/system``) raises ``ValueError`` before an import.
    """
    pkg, ns, name = _split_type(msg_type)
    listed = _interfaces(pkg) if ns == 'msg' else None
    if not listed or not {f'msg/{name}.msg', f'msg/{name}.idl'} & listed:
        raise ValueError(f'{msg_type!r} is not a message type of an installed interface package '
                         f'(none lists it under the ament index resource {INTERFACES_RESOURCE!r}); '
                         'refused, nothing imported')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def type_of_message(msg: Any) -> str:
    cls = type(msg)
    parts = cls.__module__.split('.')
    if len(parts) < 2 or not hasattr(cls, 'get_fields_and_field_types'):
        raise TypeError(f'{cls.__qualname__} is not a ROS 2 message class')
    return f'{parts[0]}/{parts[1]}/{cls.__name__}'


def canonical_cdr(raw: bytes, msg_type: str) -> bytes:
    """Re-encode rclpy's CDR bytes with zero padding and no trailing slack."""
    ts = _typestore()
    if raw[:4] != b'\x00\x01\x00\x00':
        return raw
    try:
        msgdef = ts.get_msgdef(msg_type)
        obj, _ = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, ts)
        return bytes(ts.serialize_cdr(obj, msg_type))
    except Exception:  # noqa: BLE001 - rclpy's bytes are valid CDR; keep them verbatim
        return raw
