"""The typed ``main()`` of every service: flags, session, start, serve until a stop signal, stop."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from common import stopping
from common.bus.config import bound_line, configure_logging, open_session, zenoh_config
from common.bus.service import Service, StartError
from common.keys import Keys
from common.service_flags import ServiceFlags, service_parser

__all__ = ["service_main"]


def service_main(cls: type[Service], argv: Sequence[str] | None = None) -> int:
    """The typed ``main()`` of every service: flags, session, start, serve until a signal, stop.

    Until its token is up a service has nothing to drain, so SIGINT, SIGTERM
    or SIGHUP end it at once (status 0, the session closed); once serving,
    they end it after draining, with status 0 (or the service's own
    :attr:`~common.bus.Service.exit_status`: the recorder's 1 when it lost
    samples). A bad flag (of Zenoh's, such as ``--cfg``, or the service's own: ``from_arguments`` raising
    ``ValueError``, e.g. a bad scene file) exits 2; a session that cannot
    open (no router), or a required value that never arrives at start
    (``--start-timeout``), exits 1; each with one line on stderr.
    """
    return stopping.run_until_signal(_run_service, cls, argv)


def flags_of(cls: type[Service]) -> ServiceFlags:
    """The service's flags: its light ``flags`` module's when it names one, else built from the class."""
    if cls.flags is not None:
        return cls.flags
    return ServiceFlags(cls.name, (cls.__doc__ or "").split("\n")[0], cls.add_arguments)


def _run_service(cls: type[Service], argv: Sequence[str] | None) -> int:
    parser = service_parser(flags_of(cls))
    program = parser.prog
    args = parser.parse_args(argv)
    configure_logging(args.log_level)

    def fail(error: BaseException, code: int) -> int:
        print(bound_line(f"{program}: {error}"), file=sys.stderr, flush=True)
        return code

    if not args.start_timeout > 0:
        return fail(ValueError(f"--start-timeout must be positive, got {args.start_timeout:g}"), 2)
    try:
        cls.check_installed()
        keys = Keys(args.robot)
        conf = zenoh_config(args)
    except ValueError as error:
        return fail(error, 2)
    try:
        session = open_session(conf)
    except ConnectionError as error:
        return fail(error, 1)
    with session:
        try:
            service = cls.from_arguments(session, keys, args)
        except ValueError as error:
            return fail(error, 2)
        service.start_timeout_s = args.start_timeout
        try:
            service.start()
        except StartError as error:
            return fail(error, 1)
        stop = stopping.flag_on_signal()
        try:
            service.serve(stop)
        finally:
            service.stop()
    return service.exit_status
