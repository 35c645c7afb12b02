"""
Read rosbag2 MCAP bags, closed or not, with no ROS graph: a plain generator API.

    bag = open_bag('runs/my_bag')            # BagError naming the file when it is no bag
    for m in bag.messages(topics=['/measurement']):
        m.topic, m.log_time_ns, m.msg.position
    bag.closed, bag.problems                 # filled in while reading

The MCAP files are read front to back (``mcap_records.McapScan``), which needs neither the
summary section nor the footer nor metadata.yaml: a bag whose recorder was killed is read up
to its last complete chunk (the recorder's last flush). Messages are decoded with a rosbags
typestore built from the ros2msg schemas stored in the file itself, so no message package
needs to be installed, and nothing named in a bag is ever imported. What cannot be read is
reported in ``bag.problems`` and reading goes on where it can.

No bag can crash, hang or fool the reader: only regular files are opened (a FIFO, a device,
a directory named ``*.mcap`` or a symbolic link loop is a BagError), metadata.yaml is read
only up to ``MAX_METADATA_BYTES``, the files it lists must lie inside the bag directory,
chunks are bounded and CRC-checked (``mcap_records``), and every name from a bag that goes
into a problem's text is escaped (``printable``), so that no terminal control sequence in
a topic name reaches the terminal.
"""

import collections
import errno
import os
import pathlib
import stat

from pneumatic_servo_bringup.mcap_records import Damaged, MAGIC as MCAP_MAGIC, McapScan

_SEPARATOR = '=' * 80
#: metadata.yaml of a real bag is some kB; a longer one is not read.
MAX_METADATA_BYTES = 2 ** 20
#: Distinct schemas parsed per bag at most (each parse costs some ms).
MAX_SCHEMAS = 256

BagMessage = collections.namedtuple('BagMessage', 'topic type log_time_ns data msg')
BagMessage.__doc__ = 'One recorded message: raw CDR `data` and the decoded `msg` (or None).'


def printable(text):
    r"""Return `text` with control and format characters escaped (\x1b, \u202e, ...)."""
    text = str(text)
    if text.isprintable():
        return text
    return ''.join(ch if ch.isprintable() else ch.encode('unicode_escape').decode('ascii')
                   for ch in text)


class BagError(Exception):
    """A bag that cannot be read at all; the message names the file and the problem."""

    def __init__(self, path, problem):
        super().__init__(f'{printable(path)}: {problem}')
        self.path = str(path)
        self.problem = problem


def _stat(path, what='bag'):
    """os.stat of `path`, or a BagError saying why it cannot be had."""
    try:
        return os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise BagError(path, 'a symbolic link loop') from None
        if exc.errno in (errno.ENOENT, errno.ENOTDIR):
            raise BagError(path, 'no such file or directory') from None
        raise BagError(path, f'cannot be read ({exc.strerror})') from None


def _kind(mode):
    for test, name in ((stat.S_ISDIR, 'a directory'), (stat.S_ISFIFO, 'a FIFO'),
                       (stat.S_ISSOCK, 'a socket'), (stat.S_ISCHR, 'a character device'),
                       (stat.S_ISBLK, 'a block device')):
        if test(mode):
            return name
    return 'not a regular file'


def open_regular(path):
    """
    Open `path` for binary reading only when it is a regular file; return (file, size).

    Opened without blocking (a FIFO would wait for a writer forever), then checked on the
    open descriptor, so that what was checked is what is read.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_NOCTTY', 0)
                     | getattr(os, 'O_CLOEXEC', 0))
    except OSError as exc:
        _stat(path)  # the named reason
        raise BagError(path, f'cannot be opened ({exc.strerror})') from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise BagError(path, f'is {_kind(info.st_mode)}, not a regular file: not read')
    return os.fdopen(fd, 'rb'), info.st_size


def _inside(base, name):
    """Return the file `name` of metadata.yaml as a path inside `base`, or None."""
    if not isinstance(name, str) or not name or '\0' in name:
        return None
    rel = pathlib.PurePosixPath(name)
    if rel.is_absolute() or '..' in rel.parts:
        return None
    full = base / rel
    try:
        full.resolve().relative_to(base.resolve())
    except (ValueError, OSError, RuntimeError):
        return None
    return full


def _read_metadata(meta, problems):
    """Return the rosbag2_bagfile_information of metadata.yaml, or None with a problem."""
    import yaml
    try:
        f, size = open_regular(meta)
    except BagError as exc:
        problems.append(f'{exc}; the .mcap files of the directory are read instead')
        return None
    with f:
        if size > MAX_METADATA_BYTES:
            problems.append(f'{printable(meta)}: {size} bytes, above the limit of '
                            f'{MAX_METADATA_BYTES}: not read (the .mcap files of the '
                            'directory are read instead)')
            return None
        text = f.read(MAX_METADATA_BYTES + 1)
    try:
        loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # libyaml: some ms, not 100s
        info = yaml.load(text, Loader=loader)['rosbag2_bagfile_information']
        if not isinstance(info, dict):
            raise ValueError('rosbag2_bagfile_information is not a mapping')
        return info
    except Exception as exc:  # noqa: B902 - any damage: say so, read the data files
        problems.append(f'{printable(meta)}: unreadable metadata.yaml '
                        f'({printable(str(exc)[:200])}); the .mcap files of the directory '
                        'are read instead')
        return None


def _mcap_files(path, problems):
    """(mcap files, metadata.yaml or None, metadata) of a bag directory or a bare .mcap file."""
    path = pathlib.Path(path)
    mode = _stat(path).st_mode
    if stat.S_ISREG(mode):
        return [path], None, None
    if not stat.S_ISDIR(mode):
        raise BagError(path, f'is {_kind(mode)}, neither a bag directory nor an .mcap file')
    meta = path / 'metadata.yaml'
    info = None
    if os.path.lexists(meta):
        info = _read_metadata(meta, problems)
    if info is not None:
        storage = info.get('storage_identifier')
        if storage != 'mcap':
            raise BagError(path, f'storage {printable(repr(storage))} is not supported '
                           '(only mcap)')
        names = info.get('relative_file_paths')
        names = names if isinstance(names, list) else [names]
        files = []
        for name in names:
            full = _inside(path, name)
            if full is None:
                problems.append(f'{printable(meta)}: relative_file_paths entry '
                                f'{printable(repr(name))} is not a file inside the bag '
                                'directory: not read')
            elif os.path.lexists(full):
                files.append(full)
            else:
                problems.append(f'{printable(meta)}: lists {printable(name)}, which does not '
                                'exist')
        if files:
            return files, meta, info
    found = sorted(p for p in path.glob('*.mcap'))
    if not found:
        why = f' ({problems[-1]})' if problems else ''
        raise BagError(path, 'not a bag: no readable metadata.yaml and no .mcap file in the '
                       f'directory{why}')
    return found, (meta if info is not None else None), info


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


_STORES = {}  # (type name, schema text) -> (typestore, None) or (None, error text)


def _parse_schema(type_name, text):
    """Return (the types a ros2msg schema defines, None), or (None, error text)."""
    from rosbags.typesys import get_types_from_msg
    try:
        types = {}
        for name, part in _split_definition(type_name, text).items():
            types.update(get_types_from_msg(part, name))
        return types, None
    except Exception as exc:  # noqa: B902 - whatever the parser says, report it
        return None, (str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__)


def _schema_store(type_name, text):
    """
    Return (a rosbags typestore of one schema's types, None), or (None, error text).

    Made once per process for each schema text.

    One store per schema: a bag may define a type otherwise than another bag (or than
    another schema of itself), and rosbags compiles a type's decoder once per store.
    """
    key = (type_name, text)
    if key not in _STORES:
        from rosbags.typesys import get_typestore, Stores
        types, error = _parse_schema(type_name, text)
        result = (None, error)
        if types is not None:
            try:
                store = get_typestore(Stores.EMPTY)
                store.register(types)
                if type_name not in store.fielddefs:
                    raise ValueError('the schema does not define it')
                missing = _undefined(store, type_name)
                if missing:
                    raise ValueError('it refers to undefined types ' + ', '.join(missing))
                result = (store, None)
            except Exception as exc:  # noqa: B902 - whatever rosbags says, report it
                result = (None, str(exc).splitlines()[0][:200] if str(exc) else
                          type(exc).__name__)
        if len(_STORES) >= MAX_SCHEMAS:
            _STORES.pop(next(iter(_STORES)))
        _STORES[key] = result
    return _STORES[key]


class Bag:
    """An opened bag: metadata, and messages read on demand (see module docs)."""

    def __init__(self, path, max_chunk_bytes=None):
        self.path = pathlib.Path(path)
        self.problems = []
        self.mcap_paths, self.metadata_path, self.metadata = _mcap_files(self.path,
                                                                         self.problems)
        self.mcap_path = self.mcap_paths[0]
        self.max_chunk_bytes = max_chunk_bytes
        self.size = 0
        ends = []
        for mcap in self.mcap_paths:
            f, size = open_regular(mcap)
            with f:
                if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    raise BagError(mcap, 'not an MCAP file (it does not start with the MCAP '
                                   'magic)')
                if size >= 2 * len(MCAP_MAGIC):
                    f.seek(size - len(MCAP_MAGIC))
                    ends.append(f.read() == MCAP_MAGIC)
                else:
                    ends.append(False)
            self.size += size
        self.has_footer = all(ends)
        self.truncated = False
        self._read_closed = None  # what the last full read found (None: no full read yet)
        #: {topic: its mcap_records.Schema (None when stored without)}, filled while reading.
        self.topic_schemas = {}
        self._stores = {}  # (mcap, channel id) -> the typestore of its schema
        self._decodable = {}
        self._schemas_parsed = 0

    @property
    def closed(self):
        """
        Return True when the recorder closed the bag.

        That is: the MCAP footer, and metadata.yaml when it is a bag directory (a bare .mcap
        file carries its metadata inside); after a full read also a consistent end of file
        (``mcap_records``).
        """
        closed = self.has_footer and (self.metadata is not None or self.path.is_file())
        return closed and self._read_closed is not False

    def status(self):
        """One line on how the bag was closed."""
        if self.closed:
            return 'closed'
        missing = [what for what, ok in (('metadata.yaml', self.metadata is not None
                                          or self.path.is_file()),
                                         ('MCAP footer', self.has_footer)) if not ok]
        if not missing:
            return 'DAMAGED: its end does not match its contents (see the problems)'
        return ('NOT CLOSED (no ' + ' and no '.join(missing) + '): the recorder did not '
                'finish; read up to its last flush')

    def _problem(self, text):
        if text not in self.problems:
            self.problems.append(text)

    def _can_decode(self, schema, channel, mcap):
        """Register the channel's schema once; False (and a problem) when it cannot be."""
        key = (mcap, channel.id)
        if key in self._decodable:
            return self._decodable[key]
        ok = False
        type_name = schema.name if schema is not None else '?'
        where = f'{printable(mcap)}: topic {printable(channel.topic)}'
        what = printable(repr(type_name))
        if schema is None or not schema.data:
            self._problem(f'{where}: unknown message type {what} (no schema stored); '
                          'messages counted but not decoded')
        elif schema.encoding != 'ros2msg':
            self._problem(f'{where}: schema encoding {printable(repr(schema.encoding))} of '
                          f'{what} is not supported (only ros2msg); messages not decoded')
        elif channel.message_encoding != 'cdr':
            self._problem(f'{where}: message encoding '
                          f'{printable(repr(channel.message_encoding))} is not cdr; messages '
                          'not decoded')
        elif self._schemas_parsed >= MAX_SCHEMAS:
            self._problem(f'{printable(mcap)}: more than {MAX_SCHEMAS} schemas: the '
                          'messages of the others are not decoded')
        else:
            self._schemas_parsed += 1
            store, error = _schema_store(type_name, schema.data.decode('utf8', 'replace'))
            if store is None:
                self._problem(f'{where}: unknown message type {what} (schema not '
                              f'parseable: {printable(error)}); messages not decoded')
            else:
                self._stores[key] = store
                ok = True
        self._decodable[key] = ok
        return ok

    def messages(self, topics=None, decode=True):
        """
        Yield BagMessage in file order (recording order), optionally only some topics.

        Damage ends the iteration or skips what is damaged (``mcap_records``), each with a
        problem recorded in ``self.problems``; a full read also checks the end of the file.
        """
        wanted = None if topics is None else set(topics)
        limit = {} if self.max_chunk_bytes is None else {'max_chunk_bytes':
                                                         self.max_chunk_bytes}
        closed = True
        for mcap in self.mcap_paths:
            f, size = open_regular(mcap)
            with f:
                scan = McapScan(f, size, printable(mcap), **limit)
                try:
                    for schema, channel, message in scan.messages():
                        if channel.topic not in self.topic_schemas:
                            self.topic_schemas[channel.topic] = schema
                        if wanted is not None and channel.topic not in wanted:
                            continue
                        yield self._message(schema, channel, message, decode, mcap)
                except Damaged as exc:
                    raise BagError(mcap, str(exc)) from None
                finally:
                    for problem in scan.problems:
                        self._problem(problem)
            self.truncated = self.truncated or scan.truncated
            closed = closed and scan.closed
        self._read_closed = closed

    def _message(self, schema, channel, message, decode, mcap):
        msg = None
        type_name = schema.name if schema is not None else None
        if decode and self._can_decode(schema, channel, mcap):
            try:
                msg = self._stores[(mcap, channel.id)].deserialize_cdr(message.data, type_name)
            except Exception as exc:  # noqa: B902 - one bad message, not the bag
                self._problem(f'{printable(mcap)}: topic {printable(channel.topic)}: a '
                              f'message could not be decoded as {printable(type_name)} '
                              f'({printable(exc)})')
        return BagMessage(channel.topic, type_name, message.log_time, message.data, msg)

    def topics(self):
        """{topic: (type, count)} from a full pass (does not need the summary)."""
        out = {}
        for m in self.messages(decode=False):
            t, n = out.get(m.topic, (m.type, 0))
            out[m.topic] = (t, n + 1)
        return out


def open_bag(path, max_chunk_bytes=None):
    """Open a bag directory (or a bare .mcap file); raise BagError when it is not one."""
    return Bag(path, max_chunk_bytes=max_chunk_bytes)


def read_messages(path, topics=None, decode=True):
    """Shortcut: yield the messages of the bag at `path` (see Bag.messages)."""
    yield from open_bag(path).messages(topics=topics, decode=decode)
