"""
Direct CDR codec for flat ROS 2 messages, for raw (``bytes``) subscriptions and publishes.

rclpy spends most of a same-process message delivery in Python: the generated ``__init__``
builds the ``Header`` and ``Time`` objects and every setter checks its value, both on receive
and before a publish. For messages that are flat (an optional leading ``std_msgs/Header``,
then primitives, strings and fixed-size ``float64`` arrays), the serialized form is simple
enough to read and write with precompiled ``struct.Struct`` objects instead::

    codec = FlatCodec(Measurement)
    node.create_subscription(Measurement, 'measurement', on_raw, qos, raw=True)
    sample = codec.decode(raw)            # namedtuple: sec, nanosec, frame_id, position, ...
    sample.stamp_ns, sample.position
    publisher.publish(codec.encode(stamp_ns, position=0.12, sequence=7))

Wire format (what rmw_fastrtps writes for ROS types, XCDR1 little-endian): the 4-byte
encapsulation header ``00 01 00 00``, then the fields in declaration order, each primitive
aligned to its own size counted from the first byte after the encapsulation header; a string
is a ``uint32`` byte count including the NUL terminator, then the UTF-8 bytes and the NUL.

Malformed input: ``decode`` raises :class:`DecodeError` (a ``ValueError``) for any payload
it cannot read as the type, and nothing else: an encapsulation header other than CDR
little-endian, a payload that ends inside its fields, a string whose length runs past the
payload, is 0 or does not end at a NUL, a string that is not UTF-8, and more than 3 bytes
after the last field (XCDR pads a payload to a multiple of 4 at most, so more is not this
type). The header's two option bytes are not checked (XCDR2 keeps the padding count there).
A ``bool`` byte other than 0 reads as True, as rmw_fastrtps reads it. A subscription that
decodes uses ``ros.raw_subscription``, which drops, counts and logs such payloads.

Why the functions are generated source: a per-message ``decode``/``encode`` written out as
straight-line Python (one ``unpack_from`` per run of fields between strings, keyword
parameters with the message defaults) does no per-field interpretation at call time, which
is the whole point of this module; the source is kept on ``FlatCodec.source`` for reading.
"""

import collections
import functools
import struct

from rosidl_parser.definition import Array, BasicType, NamespacedType, UnboundedString

__all__ = ['DecodeError', 'FlatCodec', 'get_codec', 'ENCAPSULATION']

ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR_LE representation id, options 0
_NS_PER_S = 1_000_000_000

# rosidl basic type -> struct code (standard sizes under '<'). 'char' and 'octet' are left
# out on purpose: rclpy maps them to str/bytes of length 1, not numbers.
_PRIMITIVE_CODES = {
    'double': 'd', 'float': 'f', 'boolean': '?',
    'int8': 'b', 'uint8': 'B', 'int16': 'h', 'uint16': 'H',
    'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q',
}
_ARRAY_ELEMENT_CODES = {'double': 'd'}

# Names the flattened header takes in records and in encode(); a message field with one of
# these names would be ambiguous.
_HEADER_NAMES = ('sec', 'nanosec', 'frame_id', 'stamp', 'stamp_ns')


#: Bytes a payload may carry after its last field: XCDR's end padding to a multiple of 4.
MAX_END_PADDING = 3


class DecodeError(ValueError):
    """A payload that is not a serialized message of the codec's type (see the module docs)."""


def _encapsulation_error(data, type_name):
    if len(data) < 4:
        return DecodeError(f'{type_name}: a {len(data)}-byte payload is shorter than the '
                           '4-byte encapsulation header')
    return DecodeError(f'{type_name}: not CDR little-endian (encapsulation '
                       f'{bytes(data[:4]).hex(" ")}, expected 00 01 xx xx)')


def _truncated_error(data, type_name, exc):
    return DecodeError(f'{type_name}: the {len(data)}-byte payload ends inside its fields '
                       f'({exc})')


def _trailing_error(data, end, type_name):
    return DecodeError(f'{type_name}: {len(data) - end} bytes after the last field (at most '
                       f'{MAX_END_PADDING} bytes of end padding belong to a payload)')


def _string_error(data, start, n, where):
    if not n:
        return DecodeError(f'{where}: string length 0 (a CDR string has at least its NUL)')
    if start + n > len(data):
        return DecodeError(f'{where}: string length {n} runs past the payload ({len(data)} '
                           f'bytes, {len(data) - start} left)')
    return DecodeError(f'{where}: the string of length {n} does not end with a NUL')


def _utf8_error(where, exc):
    return DecodeError(f'{where}: string is not UTF-8 ({exc})')


class _Field:
    """One flattened field: a primitive, a fixed array of `count` items, or a string."""

    __slots__ = ('name', 'code', 'count', 'default')

    def __init__(self, name, code, count=None, default=None):
        self.name = name
        self.code = code  # struct code, or 's' for a string
        self.count = count  # None for a scalar
        self.default = default

    @property
    def size(self):
        return struct.calcsize('<' + self.code)


class _Segment:
    """
    Fields laid out back to back between two strings, compiled once per alignment phase.

    A segment that follows a string starts at that string's NUL terminator, so that the NUL
    is one pad byte of the Struct (written as zero, skipped on read). A segment followed by
    a string ends with that string's uint32 length. The layout inside depends only on the
    segment's start offset modulo 8 (the largest alignment), hence 8 precompiled Structs;
    the first segment starts at offset 0, so it only needs phase 0.
    """

    def __init__(self, fields, after_string, string_follows, min_payload=0):
        self.fields = fields
        self.after_string = after_string
        self.string_follows = string_follows
        phases = range(8) if after_string else (0,)
        self.structs = tuple(self._compile(p, min_payload) for p in phases)

    def _compile(self, phase, min_payload):
        offset = phase
        codes = ['<']
        if self.after_string:
            codes.append('x')  # the preceding string's NUL terminator
            offset += 1
        for field in self.fields:
            size = field.size
            pad = -offset % size
            codes.append('x' * pad)
            codes.append(field.code if field.count is None else f'{field.count}{field.code}')
            offset += pad + size * (field.count or 1)
        if self.string_follows:
            pad = -offset % 4
            codes.append('x' * pad + 'I')
            offset += pad + 4
        # rmw_fastrtps pads a payload shorter than 4 bytes to 4 (std_msgs/Bool serializes to
        # 8 bytes in all); only a string-free message can be that short, so this is static.
        codes.append('x' * max(0, min_payload - offset))
        return struct.Struct(''.join(codes))


def _stamp_parts(stamp):
    """Split a stamp that is not a plain int or tuple: builtin_interfaces/Time or int-like."""
    if hasattr(stamp, 'nanosec'):
        return stamp.sec, stamp.nanosec
    return divmod(int(stamp), _NS_PER_S)


def _stamp_ns(record):
    return record.sec * _NS_PER_S + record.nanosec


def _flatten(msg_class):
    """Return (has_header, [_Field]) for `msg_class`, or raise TypeError naming the field."""
    names = list(msg_class.get_fields_and_field_types())
    types = list(msg_class.SLOT_TYPES)
    declared = msg_class.get_fields_and_field_types()
    if not names:
        raise TypeError(f'{msg_class.__name__} has no fields to encode')
    has_header = False
    fields = []
    for index, (name, slot_type) in enumerate(zip(names, types)):
        where = f'{msg_class.__name__}.{name} ({declared[name]})'
        if isinstance(slot_type, NamespacedType):
            if index == 0 and tuple(slot_type.namespaces) == ('std_msgs', 'msg') and \
                    slot_type.name == 'Header':
                has_header = True
                fields += [_Field('sec', 'i', default=0), _Field('nanosec', 'I', default=0),
                           _Field('frame_id', 's', default='')]
                continue
            raise TypeError(f'{where}: nested messages other than a leading std_msgs/Header '
                            'are not supported')
        if has_header and name in _HEADER_NAMES:
            raise TypeError(f'{where}: the name clashes with the flattened header')
        if type(slot_type) is UnboundedString:
            fields.append(_Field(name, 's'))
        elif type(slot_type) is BasicType and slot_type.typename in _PRIMITIVE_CODES:
            fields.append(_Field(name, _PRIMITIVE_CODES[slot_type.typename]))
        elif type(slot_type) is Array and type(slot_type.value_type) is BasicType and \
                slot_type.value_type.typename in _ARRAY_ELEMENT_CODES:
            fields.append(_Field(name, _ARRAY_ELEMENT_CODES[slot_type.value_type.typename],
                                 count=slot_type.size))
        else:
            raise TypeError(f'{where}: only primitives, strings and fixed-size float64 arrays '
                            'are supported')
    return has_header, fields


def _segments(fields):
    """Split the flattened fields at each string: [(_Segment, string _Field or None)]."""
    out = []
    run = []
    after_string = False
    for field in fields:
        if field.code == 's':
            out.append((run, after_string, field))
            run, after_string = [], True
        else:
            run.append(field)
    out.append((run, after_string, None))
    static_size = not any(string for _, _, string in out)
    return [(_Segment(run, after, string is not None, 4 if static_size else 0), string)
            for run, after, string in out]


class FlatCodec:
    """
    Encode and decode the CDR bytes of one flat message type without message objects.

    Built from the message class's rosidl introspection; raises TypeError naming the first
    field it cannot handle. Attributes:

    - ``record``: the namedtuple type `decode` returns; with a header its fields are
      ``sec, nanosec, frame_id`` then the message fields, plus the ``stamp_ns`` property.
      Fixed arrays come back as tuples.
    - ``fields``: the record's field names; ``has_header``; ``msg_class``;
      ``source``: the generated functions, for reading.
    """

    def __init__(self, msg_class):
        self.msg_class = msg_class
        self.has_header, flat = _flatten(msg_class)
        self.fields = tuple(f.name for f in flat)
        prototype = msg_class()
        for field in flat:
            if field.default is None:
                value = getattr(prototype, field.name)
                field.default = tuple(value) if field.count is not None else value
        namespace = {'_tuple_new': tuple.__new__, '_divmod': divmod, '_int': int,
                     '_tuple': tuple, '_len': len, '_stamp_parts': _stamp_parts,
                     '_NS': _NS_PER_S, '_ENC': ENCAPSULATION, '_ValueError': ValueError,
                     '_DecodeError': DecodeError, '_struct_error': struct.error,
                     '_UnicodeDecodeError': UnicodeDecodeError, '_string_error': _string_error,
                     '_utf8_error': _utf8_error, '_encapsulation_error': _encapsulation_error,
                     '_truncated_error': _truncated_error, '_trailing_error': _trailing_error}
        base = collections.namedtuple(msg_class.__name__ + 'Record', self.fields)
        body = {'__slots__': (), '__doc__': f'Decoded {msg_class.__name__}.'}
        if self.has_header:
            body['stamp_ns'] = property(_stamp_ns, doc='Header stamp in integer nanoseconds.')
        self.record = type(base.__name__, (base,), body)
        namespace['_R'] = self.record
        segments = _segments(flat)
        for k, (segment, _) in enumerate(segments):
            namespace[f'_S{k}'] = segment.structs if segment.after_string else \
                segment.structs[0]
        for field in flat:
            namespace['_d_' + field.name] = field.default
        self.source = (_decode_source(segments, self.fields, msg_class.__name__) + '\n\n'
                       + _encode_source(segments, flat, self.has_header, msg_class.__name__))
        exec(compile(self.source, f'<fast_cdr {msg_class.__name__}>', 'exec'), namespace)
        self.decode = namespace['decode']
        self.encode = namespace['encode']

    def decode(self, data):  # replaced per instance in __init__; here for the docs
        """
        Return the record of the serialized message `data` (bytes, CDR little-endian).

        Raises :class:`DecodeError` (a ValueError), naming the type, the field and the
        problem, for any payload that is not one of this type (see the module docs).
        """
        raise NotImplementedError

    def encode(self, *values, **fields):  # replaced per instance in __init__
        """
        Return the serialized bytes, ready for ``publisher.publish``.

        With a header: ``encode(stamp, frame_id='', *values, **fields)``, where `stamp` is
        integer nanoseconds (seconds floor-divided, so nanosec is always in [0, 1e9)), a
        ``(sec, nanosec)`` tuple or a builtin_interfaces/Time. Without a header:
        ``encode(*values, **fields)``. Values are the message fields in declaration order;
        omitted ones take the message's defaults; fixed arrays take any sequence of the
        declared length.
        """
        raise NotImplementedError

    def __repr__(self):
        return f'FlatCodec({self.msg_class.__module__}.{self.msg_class.__name__})'


@functools.lru_cache(maxsize=None)
def get_codec(msg_class):
    """Return the shared FlatCodec of `msg_class` (built on first use)."""
    return FlatCodec(msg_class)


def _targets(fields, names):
    """Unpack targets for a segment's fields; arrays unpack into one name per element."""
    out = []
    for field in fields:
        local = names[field.name]
        if field.count is None:
            out.append(local)
        else:
            out += [f'{local}_{i}' for i in range(field.count)]
    return out


def _value_expr(field, names):
    local = names[field.name]
    if field.count is None:
        return local
    return '(' + ''.join(f'{local}_{i}, ' for i in range(field.count)) + ')'


def _only_nul(segment, string):
    """Tell whether a last segment holds nothing but the preceding string's NUL."""
    return segment.after_string and not segment.fields and string is None


def _decode_source(segments, record_fields, type_name):
    # Locals are _v<index>: message field names cannot start with an underscore, so they
    # never clash with the generated helpers. _o ends as the offset just past the last field.
    names = {name: f'_v{i}' for i, name in enumerate(record_fields)}
    lines = ['def decode(data):',
             f'    """Decode serialized {type_name} bytes into a record."""',
             "    if data[:2] != b'\\x00\\x01':",
             f"        raise _encapsulation_error(data, '{type_name}')",
             '    try:']
    last = len(segments) - 1 - _only_nul(*segments[-1])
    all_fields = []
    for k, (segment, string) in enumerate(segments[:last + 1]):
        targets = _targets(segment.fields, names) + (['_n'] if string else [])
        lhs = ', '.join(targets) + (',' if len(targets) == 1 else '')
        if not segment.after_string:
            lines.append(f'        {lhs} = _S{k}.unpack_from(data, 4)')
            lines.append(f'        _o = {4 + segment.structs[0].size}')
        else:
            lines.append(f'        _s = _S{k}[(_o + 4) & 7]')
            lines.append(f'        {lhs} = _s.unpack_from(data, _o)')
            lines.append('        _o += _s.size')
        all_fields += segment.fields
        if string is not None:
            where = f"'{type_name}.{string.name}'"
            lines += ['        _e = _o + _n',
                      '        if not _n or _e > _len(data) or data[_e - 1]:',
                      f'            raise _string_error(data, _o, _n, {where})',
                      '        try:',
                      f'            {names[string.name]} = data[_o:_e - 1].decode()',
                      '        except _UnicodeDecodeError as exc:',
                      f'            raise _utf8_error({where}, exc) from None']
            # The next segment starts at the NUL; after the last string the payload ends.
            lines.append('        _o = _e - 1' if k < last else '        _o = _e')
            all_fields.append(string)
    lines += ['    except _struct_error as exc:',
              f"        raise _truncated_error(data, '{type_name}', exc) from None",
              f'    if _len(data) - _o > {MAX_END_PADDING}:',
              f"        raise _trailing_error(data, _o, '{type_name}')"]
    by_name = {f.name: f for f in all_fields}
    values = ''.join(_value_expr(by_name[n], names) + ', ' for n in record_fields)
    lines.append(f'    return _tuple_new(_R, ({values}))')
    return '\n'.join(lines) + '\n'


def _encode_source(segments, flat, has_header, type_name):
    header = ('sec', 'nanosec') if has_header else ()
    params = [f for f in flat if f.name not in header]
    signature = ['stamp=0'] if has_header else []
    signature += [f'{f.name}=_d_{f.name}' for f in params]
    lines = [f'def encode({", ".join(signature)}):',
             f'    """Serialize one {type_name}; see FlatCodec.encode."""']
    if has_header:
        lines += ['    if stamp.__class__ is _int:',
                  '        _sec, _nanosec = _divmod(stamp, _NS)',
                  '    elif stamp.__class__ is _tuple:',
                  '        _sec, _nanosec = stamp',
                  '    else:',
                  '        _sec, _nanosec = _stamp_parts(stamp)']
    for field in params:
        if field.count is not None:
            # struct would only notice a wrong total count, so two wrong arrays could cancel.
            lines += [f'    if _len({field.name}) != {field.count}:',
                      f"        raise _ValueError('{type_name}.{field.name} takes "
                      f"{field.count} values, got %d' % _len({field.name}))"]
    # _o: byte offset in the output (encapsulation included) where the next segment starts,
    # i.e. at the NUL of the string just written.
    last = len(segments) - 1 - _only_nul(*segments[-1])
    parts = ['_ENC']
    for k, (segment, string) in enumerate(segments[:last + 1]):
        args = []
        for field in segment.fields:
            if field.name in header:
                args.append('_' + field.name)
            elif field.count is None:
                args.append(field.name)
            else:
                args.append('*' + field.name)
        if string is not None:
            lines.append(f'    _b{k} = {string.name}.encode()')
            args.append(f'_len(_b{k}) + 1')
        if segment.after_string:
            lines.append(f'    _p{k} = _S{k}[(_o + 4) & 7].pack({", ".join(args)})')
            offset = f'_o += _len(_p{k}) + _len(_b{k})'
        else:
            lines.append(f'    _p{k} = _S{k}.pack({", ".join(args)})')
            offset = f'_o = {4 + segment.structs[0].size} + _len(_b{k})'
        parts.append(f'_p{k}')
        if string is not None:
            if k < last:
                lines.append(f'    {offset}')
            parts.append(f'_b{k}')
    if last < len(segments) - 1:
        parts.append("b'\\x00'")  # the last string's NUL
    lines.append(f"    return b''.join(({', '.join(parts)},))")
    return '\n'.join(lines) + '\n'
