"""
Read rosbag2 MCAP bags, closed or not, with no ROS graph: a plain generator API.

    bag = open_bag('runs/my_bag')            # BagError naming the file when it is no bag
    for m in bag.messages(topics=['/measurement']):
        m.topic, m.log_time_ns, m.msg.position
    bag.closed, bag.problems                 # filled in while reading

The MCAP file is read front to back with the mcap library's non-seeking reader, which needs
neither the summary section nor the footer nor metadata.yaml: a bag whose recorder was
killed is read up to its last complete chunk (the recorder's last flush). Messages are
decoded with a rosbags typestore built from the ros2msg schemas stored in the file itself,
so no message package needs to be installed. What cannot be read is reported in
``bag.problems`` (truncated file, unknown message type) and reading goes on where it can.
"""

import collections
import pathlib

MCAP_MAGIC = b'\x89MCAP0\r\n'
_SEPARATOR = '=' * 80

BagMessage = collections.namedtuple('BagMessage', 'topic type log_time_ns data msg')
BagMessage.__doc__ = 'One recorded message: raw CDR `data` and the decoded `msg` (or None).'


class BagError(Exception):
    """A bag that cannot be read at all; the message names the file and the problem."""

    def __init__(self, path, problem):
        super().__init__(f'{path}: {problem}')
        self.path = str(path)
        self.problem = problem


def _find_mcap(path):
    """(mcap file, metadata.yaml or None) of a bag directory or a bare .mcap file."""
    path = pathlib.Path(path)
    if not path.exists():
        raise BagError(path, 'no such file or directory')
    if path.is_file():
        return path, None
    meta = path / 'metadata.yaml'
    if meta.is_file():
        import yaml
        try:
            info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
            files = [path / name for name in info['relative_file_paths']]
        except Exception as exc:  # noqa: B902 - any damage: say so, look for the data file
            raise BagError(meta, f'unreadable metadata.yaml ({exc})') from None
        if info.get('storage_identifier') != 'mcap':
            raise BagError(path, f"storage {info.get('storage_identifier')!r} is not "
                           'supported (only mcap)')
        existing = [f for f in files if f.is_file()]
        if not existing:
            raise BagError(path, f'metadata.yaml lists {[f.name for f in files]} but none '
                           'exists')
        return existing[0], meta
    found = sorted(path.glob('*.mcap'))
    if not found:
        raise BagError(path, 'not a bag: no metadata.yaml and no .mcap file in the '
                       'directory')
    return found[0], None


def _split_definition(type_name, text):
    """ros2msg schema text -> {type name: .msg text}, root first (rosbag2's MSG: layout)."""
    parts = {}
    name, lines = type_name, []
    for line in text.splitlines():
        if line.strip() == _SEPARATOR:
            parts[name] = '\n'.join(lines)
            name, lines = None, []
        elif name is None and line.startswith('MSG: '):
            dep = line[5:].strip()
            pkg, _, short = dep.rpartition('/')
            name = dep if dep.count('/') == 2 else f'{pkg}/msg/{short}'
        else:
            lines.append(line)
    if name is not None:
        parts[name] = '\n'.join(lines)
    return parts


def _undefined(store, type_name, seen=None):
    """Type names that `type_name` uses, directly or not, and the typestore lacks."""
    seen = set() if seen is None else seen
    seen.add(type_name)
    missing = []

    def walk(detail):
        if isinstance(detail, str):
            if '/' in detail and detail not in seen:
                if detail in store.fielddefs:
                    missing.extend(_undefined(store, detail, seen))
                else:
                    seen.add(detail)
                    missing.append(detail)
        elif isinstance(detail, tuple):
            for item in detail:
                walk(item)

    for _, field_type in store.fielddefs[type_name][1]:
        walk(field_type)
    return missing


class Bag:
    """An opened bag: metadata, and messages read on demand (see module docs)."""

    def __init__(self, path):
        self.path = pathlib.Path(path)
        self.mcap_path, self.metadata_path = _find_mcap(self.path)
        with open(self.mcap_path, 'rb') as f:
            head = f.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                raise BagError(self.mcap_path, 'not an MCAP file (bad magic bytes '
                               f'{head[:8]!r})')
            f.seek(0, 2)
            self.size = f.tell()
            tail = b''
            if self.size >= 2 * len(MCAP_MAGIC):
                f.seek(-len(MCAP_MAGIC), 2)
                tail = f.read()
        self.has_footer = tail == MCAP_MAGIC
        #: True when the recorder closed the bag: the MCAP footer, and metadata.yaml when
        #: it is a bag directory (a bare .mcap file carries its metadata inside).
        self.closed = self.has_footer and (self.metadata_path is not None
                                           or self.path.is_file())
        self.metadata = None
        if self.metadata_path is not None:
            import yaml
            self.metadata = yaml.safe_load(self.metadata_path.read_text())[
                'rosbag2_bagfile_information']
        self.problems = []
        self.truncated = False
        self._store = None
        self._decodable = {}

    def status(self):
        """One line on how the bag was closed."""
        if self.closed:
            return 'closed'
        missing = [what for what, ok in (('metadata.yaml', self.metadata_path is not None
                                          or self.path.is_file()),
                                         ('MCAP footer', self.has_footer)) if not ok]
        return ('NOT CLOSED (no ' + ' and no '.join(missing) + '): the recorder did not '
                'finish; read up to its last flush')

    def _problem(self, text):
        if text not in self.problems:
            self.problems.append(text)

    def _typestore(self):
        if self._store is None:
            from rosbags.typesys import get_typestore, Stores
            self._store = get_typestore(Stores.EMPTY)
        return self._store

    def _can_decode(self, schema, channel):
        """Register the channel's schema once; False (and a problem) when it cannot be."""
        key = channel.id
        if key in self._decodable:
            return self._decodable[key]
        ok = False
        type_name = schema.name if schema is not None else '?'
        where = f'{self.mcap_path}: topic {channel.topic}'
        if schema is None or not schema.data:
            self._problem(f'{where}: unknown message type {type_name!r} (no schema stored); '
                          'messages counted but not decoded')
        elif schema.encoding != 'ros2msg':
            self._problem(f'{where}: schema encoding {schema.encoding!r} of {type_name} is '
                          'not supported (only ros2msg); messages not decoded')
        elif channel.message_encoding != 'cdr':
            self._problem(f'{where}: message encoding {channel.message_encoding!r} is not '
                          'cdr; messages not decoded')
        else:
            from rosbags.typesys import get_types_from_msg
            store = self._typestore()
            try:
                types = {}
                for name, text in _split_definition(type_name, schema.data.decode()).items():
                    if name not in store.fielddefs:
                        types.update(get_types_from_msg(text, name))
                store.register(types)
                if type_name not in store.fielddefs:
                    raise ValueError('the schema does not define it')
                missing = _undefined(store, type_name)
                if missing:
                    raise ValueError('it refers to undefined types ' + ', '.join(missing))
                ok = True
            except Exception as exc:  # noqa: B902 - whatever the parser says, report it
                self._problem(f'{where}: unknown message type {type_name!r} (schema not '
                              f'parseable: {exc}); messages not decoded')
        self._decodable[key] = ok
        return ok

    def messages(self, topics=None, decode=True):
        """
        Yield BagMessage in file order (recording order), optionally only some topics.

        A truncated file ends the iteration after the last complete chunk, with a problem
        recorded in ``self.problems``.
        """
        from mcap.reader import NonSeekingReader
        wanted = None if topics is None else set(topics)
        count = 0
        with open(self.mcap_path, 'rb') as f:
            reader = NonSeekingReader(f)
            iterator = reader.iter_messages(log_time_order=False)
            while True:
                try:
                    schema, channel, message = next(iterator)
                except StopIteration:
                    break
                except Exception as exc:  # noqa: B902 - EndOfFile, bad record, struct error
                    self.truncated = True
                    self._problem(
                        f'{self.mcap_path}: truncated or damaged file ({type(exc).__name__}'
                        f'{": " + str(exc) if str(exc) else ""}) after {count} messages at '
                        f'byte {f.tell()} of {self.size}; the messages before it were read')
                    break
                if wanted is not None and channel.topic not in wanted:
                    continue
                count += 1
                msg = None
                type_name = schema.name if schema is not None else None
                if decode and self._can_decode(schema, channel):
                    try:
                        msg = self._store.deserialize_cdr(message.data, type_name)
                    except Exception as exc:  # noqa: B902 - one bad message, not the bag
                        self._problem(f'{self.mcap_path}: topic {channel.topic}: a message '
                                      f'could not be decoded as {type_name} ({exc})')
                yield BagMessage(channel.topic, type_name, message.log_time, message.data,
                                 msg)

    def topics(self):
        """{topic: (type, count)} from a full pass (does not need the summary)."""
        out = {}
        for m in self.messages(decode=False):
            t, n = out.get(m.topic, (m.type, 0))
            out[m.topic] = (t, n + 1)
        return out


def open_bag(path):
    """Open a bag directory (or a bare .mcap file); raise BagError when it is not one."""
    return Bag(path)


def read_messages(path, topics=None, decode=True):
    """Shortcut: yield the messages of the bag at `path` (see Bag.messages)."""
    yield from open_bag(path).messages(topics=topics, decode=decode)
