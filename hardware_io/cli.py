"""``ip3d rig``, ``ip3d bridge``, ``ip3d calibrate``, ``ip3d plot-log`` and ``ip3d identify``: the hardware
commands (registered by ``ip3d/cli.py``).

Every option is checked before anything is opened (exit 2 with ``error: ...``); a run that
fails is exit 1 with its reason. The defaults of the options are the fields' of
:class:`~ip3d.hardware_io.bridge.BridgeConfig` and :class:`~ip3d.hardware_io.virtual_rig.RigConfig`
(:func:`~ip3d.hardware_io.options.add_config_option`), and a parsed command line becomes a config
field by field (:func:`~ip3d.hardware_io.options.config_from_args`).
"""
from __future__ import annotations

import sys
from pathlib import Path

from ip3d.hardware_io import bridge, camera_calibration, virtual_rig
from ip3d.hardware_io.bridge import BridgeConfig, BridgeStop
from ip3d.hardware_io.console import add_verbosity_options, configure_logging
from ip3d.hardware_io.options import (OptionError, add_config_option, config_from_args, parse_realtime_priority, parse_settings,
                      parse_window)
from ip3d.hardware_io.pacing import AUTO_PRIORITY
from ip3d.hardware_io.transport import LinkError
from ip3d.hardware_io.virtual_rig import INJECTABLE_FAULTS, RigConfig, VirtualRig

__all__ = ["add_commands", "run_bridge", "run_rig", "run_rig_key"]


def add_commands(commands) -> None:
    """The hardware subcommands on ``commands`` (an argparse sub-parsers object)."""
    _add_rig(commands)
    _add_rig_key(commands)
    _add_bridge(commands)
    camera_calibration.add_command(commands)
    _add_log_commands(commands)


# ---- ip3d rig ----
def _add_rig(commands) -> None:
    rig = commands.add_parser("rig", help="run the virtual rig (plant FMU in real time, protocol over UDP and a pty)",
                              description=virtual_rig.__doc__.split("\n\n")[0] + " Prints where it listens.")
    add_config_option(rig, RigConfig, "plant", type=Path, help="plant FMU (default: build/fmus/Rig.fmu; Cart.fmu: the rod removed)")
    rig.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="plant parameter in its own unit, e.g. psi_0=0.02 [rad]; repeatable (default: the FMU's values)")
    add_config_option(rig, RigConfig, "udp_port", type=int, help="UDP port of the protocol (0: one the system picks, see --ready-file)")
    add_config_option(rig, RigConfig, "camera_port", type=int, help="UDP port of the camera stream (0: one the system picks)")
    add_config_option(rig, RigConfig, "serial", "--no-serial", action="store_false", help="do not open a pseudo-terminal (the serial line; default: opened)")
    add_config_option(rig, RigConfig, "calibration_sheet", action="store_true",
                      help="the camera sees the calibration sheet at the sphere's height instead of the rod "
                           "(then: ip3d calibrate --camera udp://127.0.0.1:9101)")
    add_config_option(rig, RigConfig, "camera", "--no-camera", action="store_false", help="do not stream camera frames (default: streamed)")
    add_config_option(rig, RigConfig, "duration", type=float, help="stop after this many seconds of real time [s] (default: until Ctrl-C or SIGTERM)")
    add_config_option(rig, RigConfig, "max_voltage", type=float,
                      help="the drives' limit [V], positive (default: the plant FMU's V_max, 24 V in the models)")
    add_config_option(rig, RigConfig, "counts_per_m", type=float, help="encoder resolution [counts/m]")
    add_config_option(rig, RigConfig, "realtime_priority", type=parse_realtime_priority, metavar="N|auto",
                      help="run the rig's loop in SCHED_FIFO at priority N (1..99) as ip3d bridge does; auto: if "
                           "permitted; 0: the normal class (default: %(default)s)")
    add_config_option(rig, RigConfig, "drop_rate", type=float, help="fault injection: share of outgoing packets dropped [0..1] (default: %(default)g)")
    add_config_option(rig, RigConfig, "corrupt_rate", type=float, help="fault injection: share of outgoing packets corrupted [0..1] (default: %(default)g)")
    add_config_option(rig, RigConfig, "camera_pause", metavar="START,DURATION", help="fault injection: no camera frames from START for DURATION [s] (START after the first ENABLE; default: none)")
    add_config_option(rig, RigConfig, "silence", metavar="START,DURATION", help="fault injection: a disconnect from START for DURATION [s] (START after the first ENABLE; default: none)")
    rig.add_argument("--fault", action="append", default=[], metavar="NAME,START,DURATION",
                     help="fault injection: a persisting fault cause (" + ", ".join(INJECTABLE_FAULTS)
                     + ") from START for DURATION [s] after the first ENABLE; repeatable (default: none)")
    add_config_option(rig, RigConfig, "travel_limit_m", type=float, help="the limit switches close at +-this [m]")
    add_config_option(rig, RigConfig, "view", metavar="[HOST:]PORT",
                      help="serve a live view of the rig to a browser at http://HOST:PORT/ (HOST default 127.0.0.1; "
                           "port 0: a free one): the plant's true state, the voltages applied, the rendered frames "
                           "(default: none)")
    add_config_option(rig, RigConfig, "ready_file", type=Path, help="write the endpoints as JSON when ready (default: none)")
    add_config_option(rig, RigConfig, "seed", type=int, help="seed of the camera's sensor noise (default: %(default)s)")
    add_config_option(rig, RigConfig, "key_file", type=Path,
                      help="the rig's key (ip3d rig-key FILE): every frame signed and checked, unsigned or "
                           "forged ones refused (docs/protocol.md section 17; default: none, unsigned frames)")
    add_verbosity_options(rig)
    rig.set_defaults(run=run_rig)


def _fault(text: str) -> tuple[str, float, float]:
    """``NAME,START,DURATION`` of ``--fault`` (OptionError for an unknown name or a bad window)."""
    name, _, window = text.partition(",")
    if name not in INJECTABLE_FAULTS:
        raise OptionError(f"--fault {text!r}: the fault is one of {', '.join(INJECTABLE_FAULTS)}")
    return (name, *parse_window(window, f"--fault {name}"))


def run_rig(args) -> int:
    """``ip3d rig``: 0 when stopped, 2 for an option refused, 1 when the rig could not run."""
    try:  # every option is checked before anything is opened: exit 2
        config = config_from_args(
            RigConfig, args, parameters=parse_settings(args.set), faults=[_fault(text) for text in args.fault],
            camera_pause=parse_window(args.camera_pause, "--camera-pause") if args.camera_pause else None,
            silence=parse_window(args.silence, "--silence") if args.silence else None)
        rig = VirtualRig(config)
        configure_logging(virtual_rig.LOG.name, args)
    except OptionError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    from ip3d.cosim.blocks import BlockError
    from ip3d.cosim.files import OutputError

    try:
        return rig.serve()
    except OptionError as error:  # --view's address refused (in use): before the rig served
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (OSError, ValueError, BlockError, OutputError) as error:  # a port in use, the plant refusing a parameter
        print(f"error: virtual rig: {error}", file=sys.stderr)
        return 1


# ---- ip3d rig-key ----
def _add_rig_key(commands) -> None:
    parser = commands.add_parser("rig-key", help="make a rig's key file (for --key-file of ip3d rig and ip3d bridge)",
                                 description="Write a new random 256-bit key to FILE, readable by its owner only "
                                             "(mode 0600). An existing file is never replaced. Give the same file "
                                             "to the rig and to every PC that may drive it (docs/protocol.md "
                                             "section 17).")
    parser.add_argument("file", type=Path, help="the key file to create")
    parser.set_defaults(run=run_rig_key)


def run_rig_key(args) -> int:
    """``ip3d rig-key FILE``: 0 when written, 2 when refused (the file exists, or cannot be made)."""
    from ip3d.hardware_io.signing import KeyFileError, make_key_file

    try:
        make_key_file(args.file)
    except KeyFileError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"key written: {args.file} (mode 0600); start the rig and the bridge with --key-file {args.file}",
          file=sys.stderr)
    return 0


# ---- ip3d bridge ----
def _add_bridge(commands) -> None:
    parser = commands.add_parser("bridge", help="run a controller FMU against the rig in real time",
                                 description=bridge.__doc__.split("\n\n")[1])
    parser.add_argument("--fmu", type=Path, default=None,
                        help="controller FMU, e.g. build/fmus/LQRController.fmu (closed loop; default: none)")
    parser.add_argument("--rig", required=True,
                        help="the rig: serial:///dev/ttyUSB0?baud=921600 or udp://HOST:PORT (required)")
    parser.add_argument("--camera", default=None,
                        help="camera: udp://HOST:PORT (virtual rig), a directory of PNG/PGM frames, a video file or "
                             "a V4L2 device /dev/videoN (closed loop; default: none)")
    add_config_option(parser, BridgeConfig, "calibration", type=Path, help="the camera calibration JSON of ip3d calibrate")
    add_config_option(parser, BridgeConfig, "duration", type=float, help="run time [s] (default: until Ctrl-C)")
    add_config_option(parser, BridgeConfig, "log", type=Path, help="CSV log of every cycle (default: none)")
    add_config_option(parser, BridgeConfig, "rate", type=float, help="control rate [Hz]")
    add_config_option(parser, BridgeConfig, "v_max", type=float,
                      help="voltage clamp [V] (default: the controller FMU's V_max, 24 V in the models; "
                           "in open loop the Rig FMU's)")
    add_config_option(parser, BridgeConfig, "tilt_limit_deg", type=float,
                      help="stop when |psi| or |theta| exceeds this [deg]")
    add_config_option(parser, BridgeConfig, "travel_limit_m", type=float, help="stop when |x| or |y| exceeds this [m]")
    add_config_option(parser, BridgeConfig, "camera_timeout_s", type=float,
                      help="stop when no usable camera frame came for this long [s]")
    add_config_option(parser, BridgeConfig, "telemetry_timeout_s", type=float,
                      help="stop when no telemetry came for this long [s]")
    add_config_option(parser, BridgeConfig, "watchdog_ms", type=int,
                      help="the rig's watchdog: drives off when no command came for this long [ms]")
    add_config_option(parser, BridgeConfig, "rod_length", type=float,
                      help="the rig's rod, joint to sphere centre [m], for the tilt angles from the camera "
                           "(default: the Rig FMU's l, the models' Plant.rod_length; state it when the rig's rod differs)")
    parser.add_argument("--camera-position", default=None, metavar="X,Y,H",
                        help="camera centre [m] (H: height above the sphere plane) for the parallax correction "
                             "(default: none, no correction)")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="controller FMU parameter in its own unit, e.g. --set 'K[1,1]=-900' (V_max is --v-max); "
                             "repeatable (default: the FMU's values)")
    add_config_option(parser, BridgeConfig, "vision", choices=("loop", "process"),
                      help="where the camera frames are received and measured: loop: in the control loop (in the "
                           "slack before a cycle when the measurement fits there); process: in a process of their "
                           "own (only on an otherwise idle machine or with --realtime-priority; see docs/bridge.md)")
    add_config_option(parser, BridgeConfig, "realtime_priority", type=parse_realtime_priority, metavar="N|auto",
                      help="run the control loop in SCHED_FIFO at priority N (1..99; needs root, CAP_SYS_NICE or "
                           f"an rtprio limit, else refused); auto: at {AUTO_PRIORITY} if permitted, else in the "
                           "normal class (said at the start); with both, the CPUs' wake-up latency is held at 0 "
                           "where /dev/cpu_dma_latency is writable; 0: the normal class and no latency request "
                           "(default: %(default)s; see docs/bridge.md)")
    add_config_option(parser, BridgeConfig, "view", metavar="[HOST:]PORT",
                      help="serve a live view of the run to a browser at http://HOST:PORT/ (HOST default "
                           "127.0.0.1: this machine only; port 0: a free one, said at the start): plots, the "
                           "camera frame, the loop's figures and a Stop button (default: none; docs/bridge.md)")
    parser.add_argument("--voltage-steps", default=None, metavar="T:VX:VY,...",
                        help="open loop: apply these voltage steps (T [s] from the start of the run, VX, VY [V]) "
                             "instead of a controller, for identification (default: none, closed loop)")
    add_config_option(parser, BridgeConfig, "key_file", type=Path,
                      help="the rig's key (the file the rig was started with): every frame signed and checked "
                           "(docs/protocol.md section 17; default: none, unsigned frames)")
    add_verbosity_options(parser)
    parser.set_defaults(run=run_bridge)


def _steps(text: str) -> list:
    """``T:VX:VY,T:VX:VY,...`` -> [(t, vx, vy)] (OptionError for an item that is not three numbers)."""
    steps = []
    for item in text.split(","):
        try:
            t, vx, vy = (float(v) for v in item.split(":"))
        except ValueError:
            raise OptionError(f"--voltage-steps item {item!r} is not TIME:VX:VY") from None
        steps.append((t, vx, vy))
    return sorted(steps)


def _camera_position(text: str | None) -> tuple | None:
    """``X,Y,H`` [m] of ``--camera-position`` (OptionError if not three numbers); None: not given."""
    if not text:
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise OptionError(f"--camera-position is X,Y,H in metres, got {text!r}") from None


def run_bridge(args) -> int:
    """``ip3d bridge``: 0 for a requested stop, 2 for an option refused, 1 for a run that failed."""
    try:  # every option is checked before connecting: exit 2
        config = config_from_args(BridgeConfig, args, parameters=parse_settings(args.set),
                                  camera_position=_camera_position(args.camera_position),
                                  voltage_steps=_steps(args.voltage_steps) if args.voltage_steps else [])
        config.check()
        configure_logging(bridge.LOG.name, args)
        return bridge.Bridge(config).run()
    except OptionError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except (LinkError, BridgeStop) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1


# ---- ip3d plot-log, ip3d identify ----
def _add_log_commands(commands) -> None:
    from ip3d.hardware_io.identify import run_identify
    from ip3d.hardware_io.plot import run_plot_log

    plot = commands.add_parser("plot-log", help="plot a bridge log (or, with --html, any run's CSV)")
    plot.add_argument("log", type=Path, help="a CSV log of ip3d bridge --log (with --html also a simulation's CSV "
                                             "of ip3d simulate)")
    plot.add_argument("--out", type=Path, default=None,
                      help="PNG to write (with --html: the HTML file; default: LOG with .png or .html)")
    plot.add_argument("--html", action="store_true",
                      help="write one self-contained HTML file with a zoomable plot of every signal instead "
                           "(opens in a browser without a network)")
    plot.set_defaults(run=run_plot_log)

    identify = commands.add_parser("identify", help="fit the cart model (a, b per axis) from a log of voltage steps")
    identify.add_argument("log", type=Path, help="a CSV log of ip3d bridge --voltage-steps ... --log")
    identify.set_defaults(run=run_identify)
