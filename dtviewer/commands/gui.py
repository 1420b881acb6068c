"""``dtviewer gui``: the viewer window (``dtviewer`` alone opens it on the built-in demo).

Qt is imported inside :func:`run` only, so ``dtviewer --help`` and the
headless commands never load it.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "gui", help="open the viewer (default: the built-in demo)",
        description="Open the side-by-side viewer and correspondence editor. Without inputs it opens "
                    "the built-in demo.")
    p.add_argument("--source", type=Path, help="source reference mesh")
    p.add_argument("--poses", nargs="+", help="source poses: files, a folder, a glob or an .npz")
    p.add_argument("--target", type=Path, help="target reference mesh")
    p.add_argument("--markers", type=Path, help="markers (.cons or .json)")
    p.add_argument("--correspondence", type=Path, help="correspondence file (.npz)")
    p.add_argument("--project", type=Path, help="project file (.dtvproj)")
    p.add_argument("--demo", default=None, metavar="NAME",
                   help="open a built-in demo (default when no input is given: creature)")
    p.add_argument("--no-demo", action="store_true", help="start empty when no input is given")
    p.add_argument("--solve", action="store_true",
                   help="solve the correspondence once loaded (needs source, target and markers)")
    p.add_argument("--color", default=None, choices=("plain", "field", "heatmap", "unmatched"),
                   help="inspection colouring to start with")
    p.add_argument("--pose", type=int, default=None, metavar="K",
                   help="show source pose K (1-based; 0 is the reference)")
    p.add_argument("--screenshot", type=Path, metavar="OUT.png",
                   help="open, load, render, save a PNG of the whole window and exit")
    p.add_argument("--size", default=None,
                   help=f"window size WxH (default {DEFAULT_SIZE}; at least {MIN_SIZE[0]}x{MIN_SIZE[1]}, at most the "
                        "screen's available area, the window frame included; a --screenshot without a "
                        f"display at most {MAX_OFFSCREEN[0]}x{MAX_OFFSCREEN[1]})")
    p.add_argument("--canvas", choices=("image", "gl"), default=None,
                   help="how the 3-D views draw: 'image' (default; VTK renders off screen and the frame is "
                        "painted as an image, fastest under software OpenGL) or 'gl' (pyvistaqt's "
                        "QOpenGLWidget); also $DTVIEWER_CANVAS")
    p.set_defaults(func=run)


#: the smallest window ``--size`` takes (width, height)
MIN_SIZE = (200, 150)
#: the largest ``--size`` of a screenshot drawn without a screen (Qt's offscreen platform, whose
#: made-up screen bounds nothing): 8K UHD, about 2.1 GB of memory (4K: 0.8 GB); before, 16384x8192
#: took 7.6 GB and 100000x100000 crashed
MAX_OFFSCREEN = (7680, 4320)
#: ``--size`` when none is given (fitted to a smaller screen, where an explicit size is refused)
DEFAULT_SIZE = "1400x820"


def _size(text: str) -> tuple[int, int]:
    from ._common import InputError

    try:
        w, h = (int(x) for x in text.lower().split("x"))
        if w < MIN_SIZE[0] or h < MIN_SIZE[1]:
            raise ValueError
    except ValueError:
        raise InputError(f"--size {text!r}: give WIDTHxHEIGHT of at least {MIN_SIZE[0]}x{MIN_SIZE[1]}, "
                         "e.g. 1400x820") from None
    return w, h


def check_offscreen_size(text: str, size: tuple[int, int]) -> None:
    """A screenshot without a screen is at most :data:`MAX_OFFSCREEN`."""
    from ._common import InputError

    if size[0] > MAX_OFFSCREEN[0] or size[1] > MAX_OFFSCREEN[1]:
        raise InputError(f"--size {text!r}: a screenshot without a display is at most "
                         f"{MAX_OFFSCREEN[0]}x{MAX_OFFSCREEN[1]}; give a smaller size, e.g. 3840x2160")


def check_screen_size(text: str, size: tuple[int, int], available: tuple[int, int]) -> None:
    """A window on a screen is at most the screen's ``available`` area (width, height), its frame
    included (:data:`dtviewer.app.layout.FRAME`, as the window counts it when it fits itself)."""
    from dtviewer.app.layout import FRAME

    from ._common import InputError

    most = (available[0] - FRAME[0], available[1] - FRAME[1])
    if size[0] > most[0] or size[1] > most[1]:
        raise InputError(f"--size {text!r}: the screen's available area is {available[0]}x{available[1]}, "
                         f"so the window is at most {most[0]}x{most[1]} (its frame included); give at most "
                         f"that, or, for a larger --screenshot, run without a display (unset DISPLAY; at "
                         f"most {MAX_OFFSCREEN[0]}x{MAX_OFFSCREEN[1]})")


def load_inputs(window, args) -> None:
    """Load what ``args`` names into ``window`` (errors raise: the caller reports them)."""
    has_input = any(getattr(args, k) for k in ("source", "target", "poses", "markers", "correspondence",
                                                "project"))
    if args.project:
        window.open_project(args.project)
    if args.source:
        window.load_source(args.source)
    if args.target:
        window.load_target(args.target)
    if args.poses:
        window.load_poses(args.poses)
    if args.markers:
        window.load_markers(args.markers)
    if args.correspondence:
        window.load_correspondence(args.correspondence)
    if args.demo or (not has_input and not args.no_demo):
        window.open_demo(args.demo or "creature")
    if has_input or args.demo:
        window.state.undo_stack.clear()
        window.state.mark_clean()
    if args.solve:
        solve_and_wait(window)
    if args.color:
        window.set_color_mode(args.color)
        if args.color == "heatmap":
            wait_for(lambda: not window.scene.distances.busy)
            window.apply_colors()
    if args.pose is not None:
        window.set_pose(args.pose - 1)


def wait_for(done, timeout: float = 600.0) -> None:
    """Spin the Qt event loop until ``done()`` (the window stays responsive)."""
    import time

    from PySide6 import QtCore, QtWidgets

    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        QtWidgets.QApplication.processEvents(QtCore.QEventLoop.ProcessEventsFlag.AllEvents, 50)


def solve_and_wait(window) -> None:
    """Run the correspondence solve of the window's panel to its end."""
    from dtviewer.core.errors import DtviewerError

    panel = window.corr_panel
    errors = len(window.errors)
    panel.solve()
    wait_for(lambda: not panel.running)
    if window.state.correspondence is None:
        raise DtviewerError(window.errors[-1][1] if len(window.errors) > errors else "the solve did not finish")


def display_problem() -> str | None:
    """Why no window can open here (None when one can): on Linux, Qt's xcb plugin aborts the
    process when there is no X server, with a message about a missing xcb-cursor library. Checked
    before Qt starts: no ``$DISPLAY`` (nor ``$WAYLAND_DISPLAY``), or one that cannot be connected to.
    ``$QT_QPA_PLATFORM`` set (offscreen, wayland, ...) is left to Qt."""
    import os
    import sys

    if not sys.platform.startswith("linux") or os.environ.get("QT_QPA_PLATFORM"):
        return None
    if os.environ.get("WAYLAND_DISPLAY"):
        return None
    display = os.environ.get("DISPLAY")
    if not display:
        return "DISPLAY is not set"
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("xcb")
    if name is None:
        return None                     # let Qt say what is missing
    try:
        xcb = ctypes.CDLL(name)
        xcb.xcb_connect.restype = ctypes.c_void_p
        xcb.xcb_connect.argtypes = [ctypes.c_char_p, ctypes.c_void_p]
        xcb.xcb_connection_has_error.argtypes = [ctypes.c_void_p]
        xcb.xcb_disconnect.argtypes = [ctypes.c_void_p]
        conn = xcb.xcb_connect(display.encode(), None)
        try:
            failed = xcb.xcb_connection_has_error(conn) != 0
        finally:
            xcb.xcb_disconnect(conn)
    except (OSError, AttributeError):
        return None
    return f"cannot connect to the X server DISPLAY={display}" if failed else None


def quiet_toolkits() -> None:
    """A ``--screenshot`` run's stderr holds dtviewer's lines only: Qt's warnings and notes (the
    offscreen platform's "This plugin does not support propagateSizeHints()") and VTK's warnings
    (no X server for its render window) are dropped; their errors are still shown, one line each."""
    import sys

    from PySide6 import QtCore

    shown = (QtCore.QtMsgType.QtCriticalMsg, QtCore.QtMsgType.QtFatalMsg)

    def handler(mode, context, message):
        if mode in shown:
            sys.stderr.write(f"dtviewer: qt: {' '.join(str(message).split())}\n")

    QtCore.qInstallMessageHandler(handler)
    try:
        from vtkmodules.vtkCommonCore import vtkLogger
    except ImportError:
        return
    vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)


def run(args) -> int:
    import os
    import sys

    from dtviewer.core.errors import DtviewerError

    from ._common import InputError

    explicit = args.size is not None
    text = args.size if explicit else DEFAULT_SIZE
    size = _size(text)
    if args.screenshot is not None and (args.screenshot.is_dir() or args.screenshot.suffix.lower() != ".png"):
        raise InputError(f"--screenshot {args.screenshot}: give the name of a .png file to write.")
    problem = display_problem()
    if problem is not None:
        if args.screenshot is None:
            raise InputError(f"no display ({problem}): run under xvfb-run (xvfb-run -a dtviewer ...), or use "
                             "--screenshot OUT.png / the command line (dtviewer --help)")
        os.environ["QT_QPA_PLATFORM"] = "offscreen"      # a screenshot needs no screen
    if os.environ.get("QT_QPA_PLATFORM", "").split(":")[0] == "offscreen":
        check_offscreen_size(text, size)
    os.environ.setdefault("QT_API", "pyside6")
    from PySide6 import QtWidgets

    if args.screenshot is not None:
        quiet_toolkits()
    from dtviewer.app.main_window import MainWindow

    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(sys.argv[:1])
    app.setApplicationName("dtviewer")
    screen = app.primaryScreen()
    if explicit and screen is not None and app.platformName() != "offscreen":
        avail = screen.availableGeometry()
        check_screen_size(text, size, (avail.width(), avail.height()))
    elif app.platformName() == "offscreen":
        check_offscreen_size(text, size)
    # a screenshot run is a throwaway session: it never reads, writes or deletes the autosave or
    # the recent files of the user's own sessions
    window = MainWindow(canvas=args.canvas, persistent=not args.screenshot)
    window.fit_size(*size)
    previous_hook = sys.excepthook

    def hook(exc_type, exc, tb):  # an exception escaping a Qt slot: the internal-error dialog
        if issubclass(exc_type, (KeyboardInterrupt, SystemExit)):
            return previous_hook(exc_type, exc, tb)
        window.report("Internal error", exc.with_traceback(tb) if exc is not None else exc_type())

    sys.excepthook = hook
    try:
        if args.screenshot:
            # headless use: bad inputs are reported on stderr with exit code 2 (no dialog to click)
            window.ask_on_close = False
            window.interactive = False
            window.show()
            app.processEvents()
            try:
                load_inputs(window, args)
            except ValueError as exc:   # the window's own messages (the viewer shows them in dialogs)
                if isinstance(exc, DtviewerError):
                    raise
                raise InputError(str(exc)) from None
            for _ in range(3):
                app.processEvents()
            window.save_screenshot(args.screenshot)
            window.close()
            return 0
        window.show()
        app.processEvents()
        window.guard("Open", load_inputs, window, args)
        window.offer_recovery(wait=False)    # worked out on a worker; asked once it is there
        return int(app.exec())
    finally:
        sys.excepthook = previous_hook
        window.shutdown()
