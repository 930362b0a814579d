"""Message definitions and type hashes as rosbag2 stores them, read from installed interfaces.

No rclpy needed: the ``.msg`` and ``.json`` files that rosidl installs under
``share/<pkg>/msg/`` are read directly.
"""

from __future__ import annotations

import functools
import json
import re
import sys
from pathlib import Path

# Field types that are not nested messages (ROS 2 .msg primitive types).
BUILTIN_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring',
})

# rosbag2 (rosbag2_cpp LocalMessageDefinitionSource::delimiter) introduces each nested
# definition by a line of exactly 80 '=' and a line 'MSG: <name>'
# (rosbag2 docs/message_definition_encoding.md).
DEFINITION_DELIMITER = '=' * 80

_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*\Z')
_TYPE_TOKEN = re.compile(r'[A-Za-z0-9_/]+')


class MessageDefinitionNotFound(LookupError):
    """No installed interface file for a message type."""


def split_type_name(type_name: str) -> tuple[str, str]:
    """Split ``'pkg/msg/Type'`` or ``'pkg/Type'`` into ``('pkg', 'Type')``, else ValueError."""
    parts = type_name.split('/')
    if len(parts) == 3 and parts[1] == 'msg':
        package, name = parts[0], parts[2]
    elif len(parts) == 2:
        package, name = parts
    else:
        raise ValueError(f'not a message type name: {type_name!r} (expected pkg/msg/Type)')
    if not (_NAME.match(package) and _NAME.match(name)):
        raise ValueError(f'not a message type name: {type_name!r} (expected pkg/msg/Type)')
    return package, name


def _share_directories(package: str) -> list[Path]:
    """Candidate ``share/<package>`` directories: the ament index first, then ``sys.prefix``."""
    candidates = []
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(package)))
    except (ImportError, LookupError, OSError):
        # Not installed, package unknown to the index, or AMENT_PREFIX_PATH unset.
        pass
    candidates.append(Path(sys.prefix) / 'share' / package)
    return candidates


def interface_file(type_name: str, suffix: str) -> Path:
    """Path of ``share/<pkg>/msg/<Type><suffix>`` (suffix ``'.msg'`` or ``'.json'``)."""
    package, name = split_type_name(type_name)
    searched = []
    for share in _share_directories(package):
        candidate = share / 'msg' / f'{name}{suffix}'
        if candidate.is_file():
            return candidate
        searched.append(str(candidate))
    raise MessageDefinitionNotFound(
        f'no {suffix} file for {type_name!r}; looked at: {", ".join(searched)}')


@functools.lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    """The installed ``.msg`` text of a type, byte for byte (comments and blank lines kept)."""
    return interface_file(type_name, '.msg').read_bytes().decode('utf-8')


def field_type_dependencies(msg_text: str, package: str) -> list[str]:
    """Nested message types (``'pkg/Type'``) used by the fields of one ``.msg`` text, sorted.

    The first token of each non-comment line is the field (or constant) type; array
    suffixes (``[]``, ``[N]``, ``[<=N]``) and string bounds (``<=N``) are dropped. An
    unqualified name is in ``package``, except ``Header``, which means ``std_msgs/Header``.
    The result is sorted by name because rosbag2 keeps dependencies in a ``std::set``
    (rosbag2_cpp local_message_definition_source.cpp, parse_msg_dependencies).
    """
    dependencies = set()
    for line in msg_text.splitlines():
        tokens = line.split(maxsplit=1)
        if not tokens or tokens[0].startswith('#'):
            continue
        base_type = _TYPE_TOKEN.match(tokens[0])
        if base_type is None or base_type.group() in BUILTIN_TYPES:
            continue
        name = base_type.group()
        if '/' in name:
            dependencies.add('/'.join(split_type_name(name)))
        elif name == 'Header':
            dependencies.add('std_msgs/Header')
        else:
            dependencies.add(f'{package}/{name}')
    return sorted(dependencies)


@functools.lru_cache(maxsize=None)
def full_definition(type_name: str) -> str:
    """rosbag2's ``ros2msg`` schema text for ``type_name`` (e.g. ``'sensor_msgs/msg/JointState'``).

    The type's own ``.msg`` text, then each nested type once, depth first, each preceded by
    ``'\\n' + 80 '=' + '\\nMSG: pkg/Type\\n'`` — the layout of rosbag2_cpp
    ``LocalMessageDefinitionSource::get_full_text`` (``MSG:`` names carry no ``/msg/``).
    Raises MessageDefinitionNotFound when a ``.msg`` file is missing.
    """
    seen: set[str] = set()

    def expand(name: str) -> str:
        text = _msg_text(name)
        sections = [text]
        for dependency in field_type_dependencies(text, split_type_name(name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                sections.append(f'\n{DEFINITION_DELIMITER}\nMSG: {dependency}\n')
                sections.append(expand(dependency))
        return ''.join(sections)

    return expand('/'.join(split_type_name(type_name)))


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """The RIHS01 type hash string (``'RIHS01_<64 hex>'``) of a message type.

    Read from the ``type_hashes`` list of the ``.json`` type description that rosidl
    generates next to each ``.msg`` (Jazzy rclpy exposes hashes only through graph queries).
    """
    package, name = split_type_name(type_name)
    full_name = f'{package}/msg/{name}'
    description = json.loads(interface_file(type_name, '.json').read_text(encoding='utf-8'))
    for entry in description.get('type_hashes', []):
        if entry.get('type_name') == full_name:
            return entry['hash_string']
    raise MessageDefinitionNotFound(f'no type hash for {full_name!r} in its .json description')
