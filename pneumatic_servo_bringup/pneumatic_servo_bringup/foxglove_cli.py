"""
The Foxglove server's command-line options, shared by ``run_experiment`` and ``run_rig``.

No ROS imports, so that parsing a command line stays light; the server is ``foxglove_live``.
"""

DEFAULT_PORT = 8765
#: Localhost only: docs/security.md section 7 says why and how to reach it from a laptop.
DEFAULT_HOST = '127.0.0.1'


def add_arguments(parser):
    """Add ``--foxglove [PORT]`` and ``--foxglove-host`` (the experiment and rig runners)."""
    parser.add_argument('--foxglove', type=int, nargs='?', const=DEFAULT_PORT, default=None,
                        metavar='PORT', help='serve the run to the Foxglove app (WebSocket, '
                        'default port 8765): topics, time, parameters, reset services')
    parser.add_argument('--foxglove-host', default=DEFAULT_HOST, metavar='ADDRESS',
                        help='address the Foxglove server binds (default 127.0.0.1: this '
                        'machine only; docs/security.md before anything else)')


def options(args):
    """Return ``run_composed``'s ``foxglove`` from parsed arguments (None: no server)."""
    if args.foxglove is None:
        return None
    return {'port': args.foxglove, 'host': args.foxglove_host}
