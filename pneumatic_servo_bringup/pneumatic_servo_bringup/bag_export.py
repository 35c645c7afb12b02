"""
Export the loop topics of a bag as tables: one CSV (or Parquet) file per topic.

    analyze BAG --csv out/     ->  out/<label>_measurement.csv, out/<label>_reference.csv, ...

Each row is one message: ``log_time_ns``, then its fields flattened in definition order
(``header.stamp`` as ``stamp_ns``, ``header.frame_id`` as ``frame_id``, a fixed array
``tau_hat`` as ``tau_hat_0``, ``tau_hat_1``, ...). Values are in the message's SI units.
Only the loop topics of the project's types are exported (``LOOP_TYPES``, without
``/parameter_events``, which is no table); a topic of another type is left out (``analyze``
names it). CSV rows are streamed; Parquet needs pyarrow and holds a topic in memory.
"""

import csv
import dataclasses
import pathlib

from pneumatic_servo_bringup.bag_reader import open_bag
from pneumatic_servo_bringup.graph import LOOP_TOPIC_TYPES

#: The type each loop topic must have to be analysed (by the topic's last name).
LOOP_TYPES = dict(LOOP_TOPIC_TYPES, parameter_events='rcl_interfaces/msg/ParameterEvent')
#: How many elements of a sequence field are written as columns at most.
MAX_ARRAY = 64


def parquet_available():
    """Tell whether pyarrow (Parquet export) can be imported."""
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


def _flatten(prefix, value, out):
    if dataclasses.is_dataclass(value):
        names = [f.name for f in dataclasses.fields(value) if not f.name.startswith('__')]
        if names == ['sec', 'nanosec']:
            out[prefix.replace('header.stamp', 'stamp') + '_ns' if prefix else 'stamp_ns'] = \
                int(value.sec) * 1_000_000_000 + int(value.nanosec)
            return
        for name in names:
            if name == 'frame_id' and prefix == 'header':
                out['frame_id'] = getattr(value, name)
                continue
            _flatten(f'{prefix}.{name}' if prefix else name, getattr(value, name), out)
    elif hasattr(value, 'tolist') or isinstance(value, (list, tuple)):
        items = value.tolist() if hasattr(value, 'tolist') else list(value)
        for i, item in enumerate(items[:MAX_ARRAY]):
            _flatten(f'{prefix}_{i}', item, out)
    else:
        out[prefix.replace('header.', '')] = value


def rows(msg):
    """Return one message's fields flattened into {column: value} (module docs)."""
    out = {}
    _flatten('', msg, out)
    return out


def export(bag_path, out_dir, kind='csv', label='bag'):
    """Write the tables of one bag; return the paths written."""
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tables = {}  # topic -> [path, columns, file, writer] (csv) or [path, columns, rows]
    try:
        for m in open_bag(bag_path).messages():
            base = m.topic.rsplit('/', 1)[-1]
            if m.msg is None or base == 'parameter_events' or LOOP_TYPES.get(base) != m.type:
                continue
            row = {'log_time_ns': m.log_time_ns, **rows(m.msg)}
            table = tables.get(m.topic)
            if table is None:
                path = out_dir / f'{label}_{base}.{kind}'
                table = tables[m.topic] = [path, list(row), []]
                if kind == 'csv':
                    f = open(path, 'w', newline='')
                    writer = csv.DictWriter(f, fieldnames=table[1], extrasaction='ignore')
                    writer.writeheader()
                    table[2] = (f, writer)
            if kind == 'csv':
                table[2][1].writerow(row)
            else:
                table[2].append(row)
    finally:
        if kind == 'csv':
            for table in tables.values():
                table[2][0].close()
    if kind == 'parquet':
        import pyarrow
        import pyarrow.parquet
        for path, columns, table_rows in tables.values():
            data = {c: [r.get(c) for r in table_rows] for c in columns}
            pyarrow.parquet.write_table(pyarrow.table(data), path)
    return [str(table[0]) for table in tables.values()]
