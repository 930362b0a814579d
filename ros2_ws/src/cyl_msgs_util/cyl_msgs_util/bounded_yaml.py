"""
Read YAML files within limits, with numbers read as YAML 1.2 reads them.

A file is read only when it is a regular file (after symlinks) of at most ``MAX_BYTES``;
aliases (``*name``, the way to a billion-laughs expansion) are refused, and so is nesting deeper
than ``MAX_DEPTH``. Numbers in exponent form without a dot (``1e-3``, ``2E0``) are floats, as in
YAML 1.2 (PyYAML's YAML 1.1 rules read them as strings). Every refusal is a ``YamlLimitError``
with one line.
"""
from pathlib import Path
import re
import stat

import yaml

MAX_BYTES = 1 << 20  #: largest file read [bytes]
MAX_DEPTH = 32  #: deepest nesting of mappings and sequences


class YamlLimitError(ValueError):
    """A YAML file or text is beyond a limit of this module; the message names it."""


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases, with a nesting bound and YAML 1.2 exponent floats."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            line = self.peek_event().start_mark.line + 1
            raise YamlLimitError(f'YAML aliases are not allowed (line {line})')
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise YamlLimitError(f'YAML nested deeper than {MAX_DEPTH} levels')
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_BoundedLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
    list('-+0123456789'))


def load(text):
    """Parse YAML ``text`` (str or bytes) within the limits; YamlLimitError or yaml.YAMLError."""
    if len(text) > MAX_BYTES:
        raise YamlLimitError(f'YAML text larger than {MAX_BYTES} bytes')
    return yaml.load(text, Loader=_BoundedLoader)  # noqa: S506 (a SafeLoader subclass)


def read(path):
    """
    Parse the YAML file ``path`` within the limits.

    Raises YamlLimitError (not a regular file, too large, aliases, too deep), OSError or
    yaml.YAMLError.
    """
    path = Path(path)
    info = path.stat()
    if not stat.S_ISREG(info.st_mode):
        raise YamlLimitError(f'{path} is not a regular file')
    if info.st_size > MAX_BYTES:
        raise YamlLimitError(f'{path} is larger than {MAX_BYTES} bytes')
    with open(path, 'rb') as stream:
        return load(stream.read(MAX_BYTES + 1))  # a file that grew meanwhile is still bounded
