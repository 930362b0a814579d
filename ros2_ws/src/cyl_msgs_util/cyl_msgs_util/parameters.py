"""
Declarative parameter schemas, ROS-free: generate_parameter_library's YAML, loaded and checked.

A schema file holds one top-level key, its namespace, mapping each parameter to its definition::

    plant:
      mode:
        type: string
        default_value: lockstep
        description: "stepping: lockstep (wait for each command) or free_running"
        read_only: true
        validation:
          one_of<>: [["lockstep", "free_running"]]

Names nest with dots or with nested maps (a map whose ``type`` is not a string is a group).
Types: bool, int, double, string and their ``_array`` forms. Validators: ``bounds<>: [low, high]``,
``gt<>``, ``gt_eq<>``, ``lt<>``, ``lt_eq<>`` (of an array: of every entry),
``one_of<>: [[choices]]``, ``fixed_size<>: [n]``. A parameter without ``default_value`` has no
value until one is given: its user derives one (a robust controller's bounds) or the node shell
supplies it (``declare_parameters``).

``schema.check(values)`` gives checked values by name, ``schema.frozen(values)`` the immutable
value object: a frozen dataclass generated from the schema (dotted names are nested dataclasses).
The ROS declarations with descriptors are in ``node_support``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import functools
import importlib.resources
import math
from pathlib import Path

import yaml


SCALAR_TYPES = ('bool', 'int', 'double', 'string')
TYPES = SCALAR_TYPES + tuple(f'{kind}_array' for kind in SCALAR_TYPES)
VALIDATORS = ('bounds<>', 'gt<>', 'gt_eq<>', 'lt<>', 'lt_eq<>', 'one_of<>', 'fixed_size<>')
DEFINITION_KEYS = ('default_value', 'description', 'read_only', 'type', 'validation')
_ONE = {
    'bool': 'true or false',
    'int': 'a whole number',
    'double': 'a number',
    'string': 'a string',
}
_MANY = {'bool': 'booleans', 'int': 'whole numbers', 'double': 'numbers', 'string': 'strings'}
#: the one-sided bounds: validator -> (test, words for the bound a)
_LIMITS = {
    'gt<>': (lambda x, a: x > a, lambda a: 'positive' if a == 0 else f'> {a}'),
    'gt_eq<>': (lambda x, a: x >= a, lambda a: f'>= {a}'),
    'lt<>': (lambda x, a: x < a, lambda a: f'< {a}'),
    'lt_eq<>': (lambda x, a: x <= a, lambda a: f'<= {a}'),
}


class ParameterError(ValueError):
    """A value a schema refuses, or a schema that is not valid; one line naming the parameter."""


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: name (dotted when nested), type, description, default and validation."""

    name: str
    type: str  # noqa: A003 (the schema key of generate_parameter_library)
    description: str
    default: object = None  #: None: no default_value
    read_only: bool = False
    validation: tuple = ()  #: (validator, arguments) pairs, in file order

    @property
    def is_array(self) -> bool:
        return self.type.endswith('_array')

    @property
    def element_type(self) -> str:
        return self.type.removesuffix('_array')

    def argument(self, validator: str):
        """Return the first argument of ``validator``, None without it."""
        arguments = dict(self.validation).get(validator)
        return None if arguments is None else arguments[0]

    @property
    def choices(self) -> tuple | None:
        choices = self.argument('one_of<>')
        return None if choices is None else tuple(choices)

    @property
    def size(self) -> int | None:
        return self.argument('fixed_size<>')

    @property
    def bounds(self) -> tuple:
        """(lowest, highest) allowed value, None where unbounded (a strict bound as inclusive)."""
        bounds = dict(self.validation).get('bounds<>', (None, None))
        lows = [self.argument(v) for v in ('gt<>', 'gt_eq<>') if self.argument(v) is not None]
        highs = [self.argument(v) for v in ('lt<>', 'lt_eq<>') if self.argument(v) is not None]
        return (lows or bounds[:1])[0], (highs or bounds[1:])[0]

    def check(self, value, subject: str | None = None):
        """
        Return ``value`` converted (a double from an int, an array to a tuple).

        A value that is not allowed raises ParameterError naming ``subject`` (default:
        ``parameter <name>``) and what is allowed.
        """
        subject = subject or f'parameter {self.name}'
        if not self.is_array:
            return self._check_element(value, subject, value)
        if not isinstance(value, (list, tuple)) or self.size not in (None, len(value)):
            count = '' if self.size is None else f'{self.size} '
            raise ParameterError(
                f'{subject} must be a list of {count}{_MANY[self.element_type]}, got {value!r}'
            )
        return tuple(self._check_element(element, subject, value) for element in value)

    def _check_element(self, element, subject: str, value):
        kind = self.element_type
        numeric = isinstance(element, (int, float)) and not isinstance(element, bool)
        whole = numeric and math.isfinite(element) and int(element) == element
        fits = {
            'bool': isinstance(element, bool),
            'string': isinstance(element, str),
            'double': numeric,
            'int': whole,
        }
        if not fits[kind]:
            words = f'a list of {_MANY[kind]}' if self.is_array else _ONE[kind]
            raise ParameterError(f'{subject} must be {words}, got {value!r}')
        if kind == 'double' and not math.isfinite(element):
            raise ParameterError(f'{subject} must be finite, got {value!r}')
        if self.choices is not None and element not in self.choices:
            raise ParameterError(
                f'{subject} must be one of {", ".join(map(str, self.choices))}, got {value!r}'
            )
        if numeric:
            each = ' (every entry)' * self.is_array
            self._check_bounds(element, f'{subject} must be', each, value)
        return {'int': int, 'double': float}.get(kind, type(element))(element)

    def _check_bounds(self, number, must: str, each: str, value) -> None:
        for validator, (allowed, words) in _LIMITS.items():
            bound = self.argument(validator)
            if bound is not None and not allowed(number, bound):
                raise ParameterError(f'{must} {words(bound)}{each}, got {value!r}')
        low, high = dict(self.validation).get('bounds<>', (-math.inf, math.inf))
        if not low <= number <= high:
            raise ParameterError(f'{must} in [{low}, {high}]{each}, got {value!r}')


@dataclass(frozen=True)
class ParameterSchema:
    """The parameters of one node (or of the scenario), in file order."""

    namespace: str
    specs: dict  #: name -> ParameterSpec
    origin: tuple = ()  #: (package, name) of a ``package_schema``: values pickle by it

    def __iter__(self):
        return iter(self.specs.values())

    def __getitem__(self, name: str) -> ParameterSpec:
        return self.specs[name]

    @property
    def names(self) -> tuple:
        return tuple(self.specs)

    @property
    def defaults(self) -> dict:
        """Return the default of every parameter that has one."""
        return {spec.name: spec.default for spec in self if spec.default is not None}

    def subset(self, names) -> ParameterSchema:
        """Return the schema of ``names`` only, in that order."""
        specs = {name: self.specs[name] for name in names}
        return ParameterSchema(self.namespace, specs, self.origin)

    def check(self, values: dict) -> dict:
        """``values`` (of some parameters, by name) checked, converted; unknown names refused."""
        unknown = sorted(set(values) - set(self.specs))
        if unknown:
            raise ParameterError(
                f'unknown {self.namespace} parameter {unknown[0]}; allowed: '
                f'{", ".join(self.names)}'
            )
        return {name: self.specs[name].check(value) for name, value in values.items()}

    @functools.cached_property
    def values_class(self) -> type:
        """
        Return the frozen dataclass of ``frozen``.

        It has one field per parameter, dotted names nested.
        """
        cls = _values_class(_class_name(self.namespace), self.names)
        if self.origin:
            cls.__reduce__ = lambda values: (_rebuild, (self.origin, self.names, _flat(values)))
        return cls

    def frozen(self, values: dict):
        """
        Return the immutable value object of ``values``.

        It holds every parameter by name, None where unset.
        """
        missing = [name for name in self.names if name not in values]
        if missing:
            raise ParameterError(f'parameter {missing[0]} of {self.namespace} has no value')
        given = {name: value for name, value in values.items() if value is not None}
        return _build(self.values_class, values | self.check(given))


def _class_name(namespace: str) -> str:
    return ''.join(part.capitalize() for part in namespace.split('_')) + 'Parameters'


def _values_class(class_name: str, names) -> type:
    fields, groups = [], {}
    for name in names:
        head, _, rest = name.partition('.')
        if head not in groups and head not in fields:
            fields.append(head)
        if rest:
            groups.setdefault(head, []).append(rest)
    nested = {
        head: _values_class(class_name + _class_name(head), rest) for head, rest in groups.items()
    }
    typed = [(name, nested.get(name, object)) for name in fields]
    return dataclasses.make_dataclass(
        class_name, typed, frozen=True, namespace={'_groups': nested}
    )


def _build(cls: type, values: dict):
    direct = {name: value for name, value in values.items() if '.' not in name}
    for head, group in cls._groups.items():
        members = {
            name.partition('.')[2]: value
            for name, value in values.items()
            if name.startswith(head + '.')
        }
        direct[head] = _build(group, members)
    return cls(**direct)


def _flat(values, prefix: str = '') -> dict:
    """Return the values of a frozen value object by dotted name."""
    flat = {}
    for field in dataclasses.fields(values):
        value = getattr(values, field.name)
        if field.name in type(values)._groups:
            flat |= _flat(value, f'{prefix}{field.name}.')
        else:
            flat[prefix + field.name] = value
    return flat


def _rebuild(origin: tuple, names: tuple, values: dict):
    """
    Rebuild an unpickled value object as it was.

    The object is not checked: a batch's may hold arrays.
    """
    schema = package_schema(*origin)
    return _build((schema if names == schema.names else schema.subset(names)).values_class, values)


def schema_from_mapping(data, source: str) -> ParameterSchema:
    """
    Return the schema in ``data``, a schema file's content.

    ``source`` names the file in errors.
    """
    if not isinstance(data, dict) or len(data) != 1:
        raise ParameterError(
            f'parameter schema {source} must hold one namespace mapping, got {data!r}'
        )
    ((namespace, tree),) = data.items()
    specs = {}
    _collect(tree, '', f'parameter schema {source}', specs)
    return ParameterSchema(str(namespace), specs)


def _collect(tree, prefix: str, where: str, specs: dict) -> None:
    if not isinstance(tree, dict):
        raise ParameterError(f'{where}: {prefix or "the namespace"} must be a mapping')
    for key, definition in tree.items():
        name = prefix + str(key)
        if not all(part.isidentifier() for part in name.split('.')):
            raise ParameterError(f'{where}: {name!r} is not a valid parameter name')
        if isinstance(definition, dict) and isinstance(definition.get('type'), str):
            specs[name] = _spec(name, definition, f'{where}: {name}')
        else:
            _collect(definition, name + '.', where, specs)


def _spec(name: str, definition: dict, where: str) -> ParameterSpec:
    unknown = sorted(set(definition) - set(DEFINITION_KEYS))
    if unknown:
        raise ParameterError(
            f'{where}: unknown key {unknown[0]}; allowed: {", ".join(DEFINITION_KEYS)}'
        )
    if definition['type'] not in TYPES:
        raise ParameterError(
            f'{where}: type must be one of {", ".join(TYPES)}, got {definition["type"]!r}'
        )
    validation = definition.get('validation') or {}
    for validator, arguments in validation.items():
        if validator not in VALIDATORS:
            raise ParameterError(
                f'{where}: unknown validator {validator}; allowed: {", ".join(VALIDATORS)}'
            )
        if not isinstance(arguments, list) or not arguments:
            raise ParameterError(
                f'{where}: the arguments of {validator} must be a list, got {arguments!r}'
            )
    if not str(definition.get('description') or '').strip():
        raise ParameterError(f'{where}: a description is required')
    spec = ParameterSpec(
        name,
        definition['type'],
        definition['description'].strip(),
        read_only=bool(definition.get('read_only', False)),
        validation=tuple(validation.items()),
    )
    default = definition.get('default_value')
    if default is None:
        return spec
    return dataclasses.replace(spec, default=spec.check(default, f'{where}: default_value'))


def load_schema(path: str | Path) -> ParameterSchema:
    """Return the schema in the YAML file ``path``."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ParameterError(f'cannot read parameter schema {path}: {error}') from None
    return schema_from_mapping(data, path.name)


@functools.cache
def package_schema(package: str, name: str) -> ParameterSchema:
    """Return the schema ``<package>/parameters/<name>.yaml``, shipped as package data."""
    schema = load_schema(importlib.resources.files(package) / 'parameters' / f'{name}.yaml')
    return dataclasses.replace(schema, origin=(package, name))
