"""Read and write frame sequences: videos, TIFF stacks, images and image folders.

:func:`open_video` opens any supported source as one lazy :class:`FrameSequence`:

======================  ================  ==============================================
source                  ``format``        reader
======================  ================  ==============================================
``.avi``                ``"avi"``         OpenCV ``VideoCapture`` (FFmpeg backend)
``.mp4``                ``"mp4"``         OpenCV ``VideoCapture`` (FFmpeg backend)
``.mov``                ``"mov"``         OpenCV ``VideoCapture`` (FFmpeg backend)
multi-page ``.tif``     ``"tiff-stack"``  tifffile, one page per frame, dtype kept
single image            ``"image"``       PNG/JPG/BMP (OpenCV) or one-page TIFF (tifffile)
folder of images        ``"image-folder"`` one image per frame, natural sort order
======================  ================  ==============================================

Frames come back as NumPy arrays: colour as RGB ``(h, w, 3)``, grey as ``(h, w)``. Videos
are always ``uint8``; TIFFs and PNGs keep their dtype (e.g. ``uint16``).

Frame counts are verified, never taken on trust: a container's declared count
(``CAP_PROP_FRAME_COUNT``, a TIFF's shape metadata) is checked by decoding the last
declared frame and confirming nothing follows it; if that fails the frames are counted by
decoding them one by one. A file that holds fewer decodable frames than it declares is
truncated: :func:`open_video` raises :class:`~clogkit.errors.InputError` ("truncated:
header says N frames, only M readable") unless ``allow_truncated=True``, in which case the
sequence holds the M readable frames.

Every problem with an input (missing, empty, not a video, truncated, corrupt, unsupported)
raises :class:`~clogkit.errors.InputError` naming the file.
"""

from __future__ import annotations

import abc
import contextlib
import itertools
import logging
import math
import os
import re
import sys
import threading
import warnings
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from clogkit.errors import ClogkitError, ClogkitWarning, InputError, ParameterError
from clogkit.io.atomic import atomic_path

__all__ = [
    "IMAGE_EXTENSIONS",
    "TIFF_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "FrameSequence",
    "discover_sources",
    "natural_sort_key",
    "open_video",
    "quiet_decoder_logs",
    "quiet_native_output",
    "write_image",
    "write_tiff_stack",
    "write_video",
]

#: Video container extensions (lower case) and the ``format`` they report.
VIDEO_EXTENSIONS = {".avi": "avi", ".mp4": "mp4", ".mov": "mov"}
#: TIFF extensions: a multi-page TIFF is a stack, a one-page TIFF an image.
TIFF_EXTENSIONS = frozenset({".tif", ".tiff"})
#: Single-image extensions (TIFF included: a one-page TIFF is an image).
IMAGE_EXTENSIONS = frozenset({".png", ".jpg", ".jpeg", ".bmp"}) | TIFF_EXTENSIONS

# Codecs OpenCV can write here, per extension; the first is the default.
_VIDEO_CODECS = {".avi": ("FFV1", "MJPG"), ".mp4": ("mp4v",), ".mov": ("mp4v",)}

_NATURAL_SPLIT = re.compile(r"(\d+)")

# FFmpeg reads its log level once, when OpenCV first starts it, and prints from its own
# decoding threads, outside any call clogkit can wrap: quiet by default (a user's own
# setting is kept). Every decoding problem becomes one clogkit error instead.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET


def natural_sort_key(path: str | os.PathLike) -> tuple:
    """Sort key putting ``frame2`` before ``frame10`` (digit runs compare as numbers).

    Parameters
    ----------
    path : str or os.PathLike
        A file name or path; only the final component is used, case-insensitively.

    Returns
    -------
    tuple
        Alternating text and integer parts, then the name itself to break ties.
    """
    name = os.path.basename(os.fspath(path))
    parts = _NATURAL_SPLIT.split(name.casefold())
    # re.split with a capturing group alternates text, digits, text, ...: the types at
    # each position always agree, so tuples compare without TypeError.
    return (*(int(part) if index % 2 else part for index, part in enumerate(parts)), name)


def quiet_decoder_logs() -> None:
    """Silence the native decoders' own console messages (for applications, e.g. the CLI).

    FFmpeg prints decoding complaints ("Slice pointer chain broken") straight to the
    process's stderr, and OpenCV and tifffile log warnings; clogkit turns each problem
    into an :class:`~clogkit.errors.InputError` instead. FFmpeg reads its log level once,
    when OpenCV first uses it, so call this before opening any video. Library code never
    calls it: it changes process-wide settings.
    """
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET
    os.environ.setdefault("OPENCV_LOG_LEVEL", "SILENT")  # read when cv2 is first imported
    import cv2

    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    logging.getLogger("tifffile").setLevel(logging.CRITICAL)


class FrameSequence(abc.ABC):
    """A lazy, indexable sequence of frames from one source (see :func:`open_video`).

    Attributes
    ----------
    path : pathlib.Path
        The file or folder the frames come from.
    format : str
        ``"avi"``, ``"mp4"``, ``"mov"``, ``"tiff-stack"``, ``"image"`` or ``"image-folder"``.
    frame_shape : tuple of int
        ``(height, width)`` in pixels.
    is_color : bool
        True for RGB ``(h, w, 3)`` frames, False for grey ``(h, w)`` frames.
    dtype : numpy.dtype
        Pixel type (``uint8`` for videos; TIFF and PNG keep theirs).
    fps : float or None
        Frames per second where the source records it, else None.
    declared_frame_count : int or None
        The count the container declares (video header, TIFF shape), None if it declares
        none. ``len()`` is the verified count.

    Notes
    -----
    ``seq[i]`` returns one frame (negative indices count from the end); ``seq[a:b]``
    returns a list of frames; iterating yields every frame in order (sequential decoding,
    the fast way through a video). Use as a context manager or call :meth:`close`.
    """

    format: str
    path: Path
    frame_shape: tuple[int, int]
    is_color: bool
    dtype: np.dtype
    fps: float | None
    declared_frame_count: int | None

    def __init__(self) -> None:
        self._closed = False

    @abc.abstractmethod
    def __len__(self) -> int: ...

    @abc.abstractmethod
    def _read(self, index: int) -> np.ndarray:
        """Decode frame ``index`` (0 <= index < len) in the public layout."""

    def _release(self) -> None:  # noqa: B027 - optional hook, most readers hold nothing
        """Free the underlying reader."""

    def __getitem__(self, key: int | slice) -> np.ndarray | list[np.ndarray]:
        self._check_open()
        if isinstance(key, slice):
            return [self._read(index) for index in range(*key.indices(len(self)))]
        index = int(key)
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"frame {key} out of range for {len(self)} frames")
        return self._read(index)

    def __iter__(self) -> Iterator[np.ndarray]:
        self._check_open()
        for index in range(len(self)):
            yield self._read(index)

    def close(self) -> None:
        """Release the file handles; further reads raise ``ValueError``."""
        if not self._closed:
            self._closed = True
            self._release()

    def __enter__(self) -> FrameSequence:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    def __repr__(self) -> str:
        height, width = self.frame_shape
        kind = "colour" if self.is_color else "grey"
        return (
            f"<{type(self).__name__} {self.format} {os.fspath(self.path)!r}: {len(self)} "
            f"frames {width}x{height} {kind} {self.dtype}>"
        )

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"frame sequence {os.fspath(self.path)!r} is closed")

    def _check_frame(self, frame: np.ndarray, index: int, where: str | os.PathLike) -> None:
        expected = self.frame_shape + ((3,) if self.is_color else ())
        if frame.shape != expected or frame.dtype != self.dtype:
            raise InputError(
                where,
                f"frame {index} is {_describe(frame)}, but the sequence's first frame is "
                f"{_describe_shape(expected, self.dtype)}",
            )


def open_video(path: str | os.PathLike, *, allow_truncated: bool = False) -> FrameSequence:
    """Open a video, TIFF stack, image or image folder as one lazy frame sequence.

    Parameters
    ----------
    path : str or os.PathLike
        An ``.avi``/``.mp4``/``.mov`` video, a (multi-page) ``.tif``/``.tiff``, a
        ``.png``/``.jpg``/``.jpeg``/``.bmp`` image, or a folder of such images (frames in
        natural order: ``frame2`` before ``frame10``). Extensions are case-insensitive.
    allow_truncated : bool, optional
        If False (default) a file that declares more frames than it can decode raises
        :class:`~clogkit.errors.InputError`; if True the sequence holds the frames that
        really decode.

    Returns
    -------
    FrameSequence

    Raises
    ------
    clogkit.errors.InputError
        Missing path, empty file or folder, folder without images, unsupported extension,
        a file that is not the video/image it claims to be, a truncated or corrupt file.

    Examples
    --------
    >>> import clogkit as ck
    >>> with open_video(ck.data.video_path("hydrogel_clogged")) as frames:
    ...     print(len(frames), frames.frame_shape, frames.is_color)
    ...     first = frames[0]
    60 (424, 462) True
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file or folder")
    if path.is_dir():
        return _ImageFrames(path, _folder_images(path), fmt="image-folder")
    ext = path.suffix.lower()
    if ext not in VIDEO_EXTENSIONS and ext not in IMAGE_EXTENSIONS:
        raise InputError(
            path, f"unsupported file type {path.suffix or '(no extension)'!r}; {_SUPPORTED}"
        )
    if path.stat().st_size == 0:
        raise InputError(path, "empty file (0 bytes)")
    if ext in VIDEO_EXTENSIONS:
        return _VideoFrames(path, allow_truncated=allow_truncated)
    if ext in TIFF_EXTENSIONS:
        return _TiffFrames(path, allow_truncated=allow_truncated)
    return _ImageFrames(path, [path], fmt="image")


_SUPPORTED = (
    "supported: .avi .mp4 .mov videos, .tif/.tiff stacks, .png .jpg .jpeg .bmp images, "
    "image folders"
)


def discover_sources(paths: str | os.PathLike | Iterable[str | os.PathLike]) -> list[Path]:
    """Expand user-given paths into the frame sources a batch command should process.

    Parameters
    ----------
    paths : path or iterable of paths
        Each may be a video, TIFF or image file (a source by itself), or a folder:

        - a folder holding videos or multi-page TIFF stacks yields each of them, in
          natural order (single images beside them, e.g. a background snapshot, are
          ignored, with a :class:`~clogkit.errors.ClogkitWarning` naming them);
        - a folder holding only images (one-page TIFFs included) is ONE image-folder
          source;
        - sub-folders one level down (e.g. per-chamber or per-trial folders) are expanded
          the same way, after the folder's own files.

    Returns
    -------
    list of pathlib.Path
        Sources in order, duplicates removed; each can be passed to :func:`open_video`.

    Raises
    ------
    clogkit.errors.InputError
        A missing path, an unsupported file, or a folder where nothing usable is found.
    """
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    sources: list[Path] = []
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise InputError(path, "no such file or folder")
        if path.is_file():
            ext = path.suffix.lower()
            if ext not in VIDEO_EXTENSIONS and ext not in IMAGE_EXTENSIONS:
                raise InputError(
                    path,
                    f"unsupported file type {path.suffix or '(no extension)'!r}; {_SUPPORTED}",
                )
            found = [path]
        else:
            found = _folder_sources(path)
            for sub in sorted(_visible(path, dirs=True), key=natural_sort_key):
                found.extend(_folder_sources(sub))
            if not found:
                raise InputError(
                    path,
                    f"no videos, TIFF stacks or images found here or one level down; {_SUPPORTED}",
                )
        for source in found:
            if source not in sources:
                sources.append(source)
    return sources


# ----------------------------------------------------------------------------- folders


def _visible(folder: Path, *, dirs: bool) -> list[Path]:
    try:
        entries = list(folder.iterdir())
    except OSError as exc:
        raise InputError(folder, f"cannot list folder ({exc.strerror or exc})") from None
    return [
        entry
        for entry in entries
        if not entry.name.startswith(".") and (entry.is_dir() if dirs else entry.is_file())
    ]


def _folder_images(folder: Path) -> list[Path]:
    files = _visible(folder, dirs=False)
    if not files and not _visible(folder, dirs=True):
        raise InputError(folder, "empty folder")
    images = sorted(
        (f for f in files if f.suffix.lower() in IMAGE_EXTENSIONS), key=natural_sort_key
    )
    if not images:
        videos = [f.name for f in files if f.suffix.lower() in VIDEO_EXTENSIONS]
        hint = f" (it holds videos, e.g. {videos[0]!r}: open those one by one)" if videos else ""
        raise InputError(folder, f"folder holds no images (.png .jpg .jpeg .bmp .tif){hint}")
    return images


def _folder_sources(folder: Path) -> list[Path]:
    """The sources made of one folder's own files (not its sub-folders)."""
    files = _visible(folder, dirs=False)
    stacks = []
    images = []
    for file in files:
        ext = file.suffix.lower()
        if ext in VIDEO_EXTENSIONS or (ext in TIFF_EXTENSIONS and _tiff_is_stack(file)):
            stacks.append(file)
        elif ext in IMAGE_EXTENSIONS:
            images.append(file)
    if stacks:
        if images:
            # a trial saved as single frames next to a video would otherwise vanish
            # from the batch without a word
            names = sorted((f.name for f in images), key=natural_sort_key)
            shown = ", ".join(names[:3]) + (
                f", ... ({len(names)} in all)" if len(names) > 3 else ""
            )
            warnings.warn(
                f"{folder}: {len(names)} single image(s) beside the videos ignored ({shown}); "
                "put an image sequence in a folder of its own to analyse it",
                ClogkitWarning,
                stacklevel=2,
            )
        return sorted(stacks, key=natural_sort_key)
    return [folder] if images else []


def _tiff_is_stack(path: Path) -> bool:
    """Whether a TIFF holds more than one frame (unreadable ones count as stacks, so that
    opening them reports the problem instead of silently folding them into a folder)."""
    import tifffile

    try:
        with _capture_tifffile_log(), tifffile.TiffFile(path) as tif:
            return _tiff_layout(tif.series[0])[0] > 1
    except Exception:
        return True


# ----------------------------------------------------------------------------- videos


class _NativeOutput:
    """What the native decoders printed on the process's stderr during a call."""

    text = ""


_NATIVE_LOCK = threading.RLock()


@contextlib.contextmanager
def quiet_native_output() -> Iterator[_NativeOutput]:
    """Keep OpenCV's, FFmpeg's and the image libraries' own messages off the console.

    OpenCV logs through its own logger (silenced here for the call); libpng, libjpeg and
    FFmpeg print straight to file descriptor 2, which no logging setting reaches, so fd 2
    is pointed at a temporary file for the call and restored after it. What they printed
    is handed back (``.text``) for clogkit's own one-line error. Process-wide while it
    lasts (a lock keeps threads of this process from nesting it). Every clogkit reader
    that calls OpenCV on a user's file does so inside it.

    Examples
    --------
    >>> import cv2, numpy as np
    >>> with quiet_native_output() as native:
    ...     image = cv2.imdecode(np.frombuffer(b"\\x89PNG\\r\\n\\x1a\\n", np.uint8), 1)
    >>> image is None
    True
    """
    import tempfile

    import cv2

    output = _NativeOutput()
    with _NATIVE_LOCK:
        previous = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
        try:
            saved = os.dup(2)
        except OSError:  # no stderr at all: nothing can reach the console anyway
            saved = None
        try:
            if saved is None:
                yield output
                return
            with tempfile.TemporaryFile() as sink:
                for stream in {id(s): s for s in (sys.stderr, sys.__stderr__)}.values():
                    with contextlib.suppress(Exception):
                        stream.flush()  # what Python already printed goes out first
                os.dup2(sink.fileno(), 2)
                try:
                    yield output
                finally:
                    os.dup2(saved, 2)
                    sink.seek(0)
                    output.text = sink.read(4096).decode("utf-8", errors="replace")
        finally:
            if saved is not None:
                os.close(saved)
            cv2.utils.logging.setLogLevel(previous)


def _capture_api() -> int:
    import cv2

    # FFmpeg reads AVI, MP4 and MOV alike; other backends (GStreamer, the built-in MJPEG
    # reader) count and seek differently, so use them only where FFmpeg is missing.
    return cv2.CAP_FFMPEG if cv2.videoio_registry.hasBackend(cv2.CAP_FFMPEG) else cv2.CAP_ANY


def _sniff_container(path: Path) -> str | None:
    with open(path, "rb") as handle:
        head = handle.read(12)
    if head[:4] == b"RIFF" and head[8:12] == b"AVI ":
        return "avi"
    if head[4:8] in (b"ftyp", b"moov", b"mdat", b"wide", b"free", b"skip"):
        return "quicktime"
    return None


class _VideoFrames(FrameSequence):
    """Frames of an AVI/MP4/MOV through OpenCV, decoded on demand.

    Verification at open: read frame 0; if the header declares N > 0 frames, seek to
    frame N-1, decode it and check that no frame follows. If any step fails, count the
    frames by decoding them all from the start (and, since seeking proved unreliable for
    this file, reach random frames by decoding forward from the start, not by seeking).
    """

    def __init__(self, path: Path, *, allow_truncated: bool) -> None:
        super().__init__()
        import cv2

        self.path = path
        self.format = VIDEO_EXTENSIONS[path.suffix.lower()]
        self._cap = None
        self._api = _capture_api()
        cap = self._new_capture()
        try:
            with quiet_native_output():
                declared = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
                fps = float(cap.get(cv2.CAP_PROP_FPS))
                ok, first = cap.read()
            self.declared_frame_count = declared if declared > 0 else None
            self.fps = fps if math.isfinite(fps) and fps > 0 else None
            if not ok or first is None:
                raise InputError(path, self._too_few_message(0))
            samples = [first]
            count = None
            if self.declared_frame_count is not None:
                count, last = self._check_declared_count(cap, self.declared_frame_count)
                if last is not None:
                    samples.append(last)
            self._seekable = count is not None
        except BaseException:
            with quiet_native_output():
                cap.release()
            raise
        self._cap = cap
        self._next = None  # index the capture will decode next; None = unknown position
        if count is None:
            count, last = self._count_by_decoding()
            samples.append(last)
            if self.declared_frame_count is not None and count < self.declared_frame_count:
                if not allow_truncated:
                    self.close()
                    raise InputError(path, self._too_few_message(count))
        self._count = count
        self.frame_shape = (int(first.shape[0]), int(first.shape[1]))
        self.dtype = first.dtype
        # FFmpeg hands grey codecs back as three equal BGR channels: a video is grey if
        # its first and last frames have equal channels.
        self.is_color = not all(_equal_channels(sample) for sample in samples)

    def _too_few_message(self, readable: int) -> str:
        if self.declared_frame_count is None:
            return "no frame can be decoded (corrupt or truncated video)"
        return (
            f"truncated: header says {self.declared_frame_count} frames, only {readable} readable"
        )

    def _new_capture(self):
        import cv2

        with quiet_native_output():
            cap = cv2.VideoCapture(os.fspath(self.path), self._api)
            opened = cap.isOpened()
            if not opened:
                cap.release()
        if not opened:
            container = _sniff_container(self.path)
            if container is None:
                problem = "not a video file (no AVI or MP4/MOV header found)"
            else:
                kind = "AVI" if container == "avi" else "MP4/MOV"
                problem = (
                    f"{kind} header found but the video cannot be opened (truncated or corrupt)"
                )
            raise InputError(self.path, problem)
        return cap

    def _check_declared_count(self, cap, declared: int) -> tuple[int | None, np.ndarray | None]:
        """Seek to the last declared frame: its count if it decodes and nothing follows."""
        import cv2

        with quiet_native_output():
            if declared == 1:
                last = None  # frame 0 already decoded
                ok = True
            else:
                ok = cap.set(cv2.CAP_PROP_POS_FRAMES, declared - 1)
                ok, last = cap.read() if ok else (False, None)
            if ok and not cap.grab():
                return declared, last
        return None, None

    def _count_by_decoding(self) -> tuple[int, np.ndarray]:
        self._rewind()
        count, last = 0, None
        with quiet_native_output():
            while True:
                ok, frame = self._cap.read()
                if not ok or frame is None:
                    break
                count, last = count + 1, frame
        self._next = None
        return count, last

    def _rewind(self) -> None:
        with quiet_native_output():
            self._cap.release()
        self._cap = self._new_capture()
        self._next = 0

    def __len__(self) -> int:
        return self._count

    def _read(self, index: int) -> np.ndarray:
        import cv2

        if index != self._next:
            if self._seekable:
                with quiet_native_output():
                    self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
                self._next = index
            else:
                if self._next is None or index < self._next:
                    self._rewind()
                while self._next < index:
                    with quiet_native_output():
                        grabbed = self._cap.grab()
                    if not grabbed:
                        raise InputError(self.path, f"frame {self._next} cannot be decoded")
                    self._next += 1
        with quiet_native_output():
            ok, frame = self._cap.read()
        if not ok or frame is None:
            self._next = None
            raise InputError(self.path, f"frame {index} cannot be decoded")
        self._next = index + 1
        frame = (
            frame[..., 0].copy() if not self.is_color else cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        )
        self._check_frame(frame, index, self.path)
        return frame

    def _release(self) -> None:
        if self._cap is not None:
            with quiet_native_output():
                self._cap.release()
            self._cap = None


def _equal_channels(frame: np.ndarray) -> bool:
    if frame.ndim == 2:
        return True
    return bool(
        np.array_equal(frame[..., 0], frame[..., 1])
        and np.array_equal(frame[..., 1], frame[..., 2])
    )


# ----------------------------------------------------------------------------- TIFF


class _TifffileLogCapture(logging.Handler):
    def __init__(self) -> None:
        super().__init__(level=logging.ERROR)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@contextlib.contextmanager
def _capture_tifffile_log() -> Iterator[_TifffileLogCapture]:
    """Collect tifffile's error log records (how it reports a broken page chain)."""
    logger = logging.getLogger("tifffile")
    handler = _TifffileLogCapture()
    logger.addHandler(handler)
    try:
        yield handler
    finally:
        logger.removeHandler(handler)


def _tiff_layout(series) -> tuple[int, str]:
    """Frames in a tifffile series and how each page is laid out ("YX", "YXS", "SYX")."""
    axes, shape = series.axes, series.shape
    for layout in ("YX", "YXS", "SYX"):
        if axes.endswith(layout):
            leading = axes[: -len(layout)]
            if "S" in layout and shape[axes.index("S")] not in (3, 4):
                continue
            # Planar samples first ("SYX") are colour only when tagged RGB; otherwise
            # they could as well be three grey frames.
            if layout == "SYX" and series.keyframe.photometric != 2:  # PHOTOMETRIC.RGB
                continue
            if len(leading) == 0:
                return 1, layout
            if len(leading) == 1 and leading not in "CS":
                return int(shape[0]), layout
    raise ValueError(
        f"unsupported TIFF layout (axes {axes!r}, shape {tuple(shape)}): "
        "clogkit reads stacks of grey or RGB frames"
    )


class _TiffFrames(FrameSequence):
    """Pages of a TIFF read one at a time with tifffile (dtype kept).

    Verification at open: the frame count comes from the first series' shape; the last
    frame is decoded, and tifffile's own complaints (a page chain pointing past the end of
    the file) count as corruption. On failure, frames are decoded from the start to count
    the readable ones.
    """

    def __init__(self, path: Path, *, allow_truncated: bool) -> None:
        super().__init__()
        import tifffile

        self.path = path
        self._tif = None
        self._memmap = None
        try:
            with _capture_tifffile_log() as open_log:
                tif = tifffile.TiffFile(path)
        except Exception as exc:
            raise InputError(path, f"not a readable TIFF ({_reason(exc)})") from None
        self._tif = tif
        try:
            with _capture_tifffile_log() as log:
                if not tif.series:
                    raise ValueError("TIFF holds no image data")
                series = tif.series[0]
                declared, self._layout = _tiff_layout(series)
        except Exception as exc:
            self.close()
            raise InputError(path, _reason(exc)) from None
        self.declared_frame_count = declared
        problems = [m for m in open_log.messages + log.messages if _is_structure_problem(m)]
        last = None
        try:
            with _capture_tifffile_log() as log:
                if len(series) != declared:
                    # One IFD for many frames (e.g. large ImageJ stacks): map the data.
                    self._memmap = tifffile.memmap(path, series=0, mode="r")
                last = self._decode(declared - 1)
            problems += [m for m in log.messages if _is_structure_problem(m)]
        except Exception as exc:
            problems.append(_reason(exc))
        if problems:
            readable = self._count_readable(declared)
            if readable == 0:
                self.close()
                raise InputError(path, f"corrupt TIFF ({problems[0]})")
            if not allow_truncated:
                self.close()
                if readable < declared:
                    raise InputError(
                        path, f"truncated: header says {declared} frames, only {readable} readable"
                    )
                raise InputError(path, f"corrupt or truncated TIFF ({problems[0]})")
            declared = readable
            last = self._decode(readable - 1)
        self._count = declared
        self.format = "tiff-stack" if declared > 1 else "image"
        self.frame_shape = (int(last.shape[0]), int(last.shape[1]))
        self.is_color = last.ndim == 3
        self.dtype = last.dtype
        self.fps = _tiff_fps(tif)

    def _decode(self, index: int) -> np.ndarray:
        if self._memmap is not None:
            page = np.array(self._memmap[index] if self.declared_frame_count > 1 else self._memmap)
        else:
            page = self._tif.asarray(key=index, series=0)
        if self._layout == "SYX":
            page = np.moveaxis(page, 0, -1)
        if page.ndim == 3 and page.shape[-1] == 4:
            page = page[..., :3]  # drop alpha
        return np.ascontiguousarray(page)

    def _count_readable(self, declared: int) -> int:
        readable = 0
        with _capture_tifffile_log():
            for index in range(declared):
                try:
                    self._decode(index)
                except Exception:
                    break
                readable += 1
        return readable

    def __len__(self) -> int:
        return self._count

    def _read(self, index: int) -> np.ndarray:
        try:
            with _capture_tifffile_log():
                frame = self._decode(index)
        except Exception as exc:
            raise InputError(self.path, f"frame {index} cannot be read ({_reason(exc)})") from None
        self._check_frame(frame, index, self.path)
        return frame

    def _release(self) -> None:
        self._memmap = None
        if self._tif is not None:
            self._tif.close()
            self._tif = None


def _is_structure_problem(message: str) -> bool:
    """Whether a tifffile log message is about the file's structure (pages, IFDs,
    offsets: a truncated or corrupt file) rather than, say, odd metadata."""
    lowered = message.lower()
    return any(word in lowered for word in ("page", "ifd", "offset", "corrupt"))


def _tiff_fps(tif) -> float | None:
    """Frame rate from tifffile shaped metadata ("fps") or ImageJ ("fps", "finterval")."""
    candidates = []
    for meta in tif.shaped_metadata or ():
        candidates.append(meta.get("fps"))
    imagej = tif.imagej_metadata or {}
    candidates.append(imagej.get("fps"))
    finterval = imagej.get("finterval")
    if isinstance(finterval, (int, float)) and finterval > 0:
        candidates.append(1.0 / finterval)
    for value in candidates:
        if isinstance(value, (int, float)) and math.isfinite(value) and value > 0:
            return float(value)
    return None


def _reason(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


# ----------------------------------------------------------------------------- images


def _read_image(path: Path) -> np.ndarray:
    """One image file as a grey (h, w) or RGB (h, w, 3) array, dtype kept."""
    import cv2

    if path.suffix.lower() in TIFF_EXTENSIONS:
        with _TiffFrames(path, allow_truncated=False) as tiff:
            if len(tiff) != 1:
                raise InputError(path, f"is a stack of {len(tiff)} frames, not one image")
            return tiff[0]
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None
    if data.size == 0:
        raise InputError(path, "empty file (0 bytes)")
    with quiet_native_output() as native:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    kind = path.suffix.lower().lstrip(".").upper()
    if image is None:
        raise InputError(path, f"not a readable {kind} image")
    # libjpeg fills what it cannot decode with grey and only says so on stderr: a picture
    # with corrupt or missing data is an error, not a frame
    damage = [
        line.strip()
        for line in native.text.splitlines()
        if line.startswith(("Corrupt JPEG data", "Premature end of JPEG", "libpng error"))
    ]
    if damage:
        raise InputError(path, f"corrupt {kind} image ({damage[0]})")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    elif image.ndim == 3:
        code = cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB
        image = cv2.cvtColor(image, code)
    return image


class _ImageFrames(FrameSequence):
    """One image, or a folder of images, one file per frame (first file sets the shape)."""

    def __init__(self, path: Path, files: Sequence[Path], *, fmt: str) -> None:
        super().__init__()
        self.path = path
        self.format = fmt
        self._files = list(files)
        first = _read_image(self._files[0])
        self.frame_shape = (int(first.shape[0]), int(first.shape[1]))
        self.is_color = first.ndim == 3
        self.dtype = first.dtype
        self.fps = None
        self.declared_frame_count = None

    @property
    def files(self) -> list[Path]:
        """The image files, in frame order."""
        return list(self._files)

    def __len__(self) -> int:
        return len(self._files)

    def _read(self, index: int) -> np.ndarray:
        file = self._files[index]
        frame = _read_image(file)
        self._check_frame(frame, index, file)
        return frame


def _describe_shape(shape: tuple[int, ...], dtype) -> str:
    height, width = shape[:2]
    kind = "colour" if len(shape) == 3 else "grey"
    return f"{width}x{height} {kind} {np.dtype(dtype)}"


def _describe(frame: np.ndarray) -> str:
    if frame.ndim in (2, 3):
        return _describe_shape(frame.shape, frame.dtype)
    return f"shape {frame.shape} {frame.dtype}"


# ----------------------------------------------------------------------------- writers


def _first_and_rest(frames: Iterable[np.ndarray]) -> tuple[np.ndarray, Iterator[np.ndarray]]:
    iterator = iter(frames)
    try:
        first = next(iterator)
    except StopIteration:
        raise ParameterError("no frames to write") from None
    return np.asarray(first), iterator


def _check_same(frame: np.ndarray, first: np.ndarray, index: int) -> np.ndarray:
    frame = np.asarray(frame)
    if frame.shape != first.shape or frame.dtype != first.dtype:
        raise ParameterError(
            f"frame {index} is {_describe(frame)} but frame 0 is {_describe(first)}: "
            "all frames must share size, colour and dtype"
        )
    return frame


def _check_frame_layout(frame: np.ndarray) -> None:
    if not (frame.ndim == 2 or (frame.ndim == 3 and frame.shape[2] == 3)):
        raise ParameterError(
            f"frames must be grey (h, w) or RGB (h, w, 3) arrays, got shape {frame.shape}"
        )


def write_video(
    path: str | os.PathLike,
    frames: Iterable[np.ndarray],
    *,
    fps: float = 30.0,
    codec: str | None = None,
) -> Path:
    """Write frames to a video file atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; the extension picks the container: ``.avi``, ``.mp4`` or ``.mov``.
    frames : iterable of numpy.ndarray
        ``uint8`` frames, all grey ``(h, w)`` or all RGB ``(h, w, 3)``, same size; a
        generator is consumed one frame at a time. Width and height must be even (the
        encoders here silently crop odd sizes, so they are refused).
    fps : float, optional
        Frame rate stored in the container (frames per second).
    codec : str, optional
        FourCC: ``"FFV1"`` (lossless; default for ``.avi``), ``"MJPG"`` (``.avi``, lossy),
        ``"mp4v"`` (default and only choice for ``.mp4``/``.mov``, lossy). H.264
        (``avc1``) cannot be written by this OpenCV build.

    Returns
    -------
    pathlib.Path
        ``path``. Nothing is left at ``path`` if writing fails part-way.

    Raises
    ------
    clogkit.errors.ParameterError
        Unsupported extension or codec, no frames, bad frame shape/dtype, odd size.
    clogkit.errors.InputError
        OpenCV cannot open a writer for this file.
    """
    import cv2

    path = Path(path)
    ext = path.suffix.lower()
    if ext not in _VIDEO_CODECS:
        raise ParameterError(
            f"{path}: cannot write video with extension {path.suffix!r}; use .avi, .mp4 or .mov"
        )
    allowed = _VIDEO_CODECS[ext]
    if codec is None:
        fourcc = allowed[0]
    else:
        matches = [name for name in allowed if name.lower() == str(codec).lower()]
        if not matches:
            raise ParameterError(
                f"codec {codec!r} cannot be written to {ext} here; choose from {allowed}"
            )
        fourcc = matches[0]
    if not (math.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be a positive number, got {fps!r}")
    first, rest = _first_and_rest(frames)
    _check_frame_layout(first)
    if first.dtype != np.uint8:
        raise ParameterError(
            f"video frames must be uint8, got {first.dtype}; use write_tiff_stack to keep "
            "other dtypes"
        )
    height, width = first.shape[:2]
    if height % 2 or width % 2:
        raise ParameterError(
            f"frame size {width}x{height}: video encoders here need even width and height "
            "(they would crop silently); crop or pad the frames, or use write_tiff_stack"
        )
    is_color = first.ndim == 3
    with atomic_path(path) as tmp:
        with quiet_native_output():
            writer = cv2.VideoWriter(
                os.fspath(tmp),
                _capture_api(),
                cv2.VideoWriter_fourcc(*fourcc),
                float(fps),
                (int(width), int(height)),
                is_color,
            )
        if not writer.isOpened():
            writer.release()
            raise InputError(path, f"OpenCV cannot open a {fourcc} video writer for this file")
        try:
            for index, frame in enumerate(itertools.chain([first], rest)):
                frame = _check_same(frame, first, index)
                if is_color:
                    frame = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
                writer.write(np.ascontiguousarray(frame))
        finally:
            writer.release()
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise ClogkitError(f"{path}: OpenCV wrote no data ({fourcc})")
    return path


def write_tiff_stack(
    path: str | os.PathLike, frames: Iterable[np.ndarray], *, fps: float | None = None
) -> Path:
    """Write frames as a multi-page TIFF atomically (one page per frame, dtype kept).

    Parameters
    ----------
    path : str or os.PathLike
        Destination ``.tif``/``.tiff`` file.
    frames : iterable of numpy.ndarray
        Grey ``(h, w)`` or RGB ``(h, w, 3)`` frames of one size and dtype; a generator is
        written page by page.
    fps : float, optional
        Frame rate, stored in the TIFF's shape metadata and read back by
        :func:`open_video`.

    Returns
    -------
    pathlib.Path
    """
    import tifffile

    path = Path(path)
    if path.suffix.lower() not in TIFF_EXTENSIONS:
        raise ParameterError(f"{path}: a TIFF stack needs a .tif or .tiff extension")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be a positive number, got {fps!r}")
    first, rest = _first_and_rest(frames)
    _check_frame_layout(first)
    photometric = "rgb" if first.ndim == 3 else "minisblack"
    metadata = {} if fps is None else {"fps": float(fps)}
    with atomic_path(path) as tmp, tifffile.TiffWriter(tmp) as writer:
        for index, frame in enumerate(itertools.chain([first], rest)):
            frame = _check_same(frame, first, index)
            # contiguous=True appends pages to one series; tifffile updates its shape.
            writer.write(frame, contiguous=True, photometric=photometric, metadata=metadata)
    return path


def write_image(path: str | os.PathLike, frame: np.ndarray) -> Path:
    """Write one grey or RGB frame as an image file atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; ``.png`` (lossless, ``uint8`` or ``uint16``), ``.tif``/``.tiff``
        (any dtype), ``.bmp`` or ``.jpg``/``.jpeg`` (lossy, ``uint8``).
    frame : numpy.ndarray
        Grey ``(h, w)`` or RGB ``(h, w, 3)``.

    Returns
    -------
    pathlib.Path
    """
    import cv2

    path = Path(path)
    ext = path.suffix.lower()
    if ext not in IMAGE_EXTENSIONS:
        raise ParameterError(f"{path}: cannot write an image with extension {path.suffix!r}")
    frame = np.asarray(frame)
    _check_frame_layout(frame)
    if ext in TIFF_EXTENSIONS:
        import tifffile

        photometric = "rgb" if frame.ndim == 3 else "minisblack"
        with atomic_path(path) as tmp:
            tifffile.imwrite(tmp, frame, photometric=photometric)
        return path
    encodable = {".png": (np.uint8, np.uint16)}.get(ext, (np.uint8,))
    if frame.dtype not in encodable:
        raise ParameterError(f"{ext} images cannot hold {frame.dtype} pixels; use .tif")
    bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR) if frame.ndim == 3 else frame
    ok, encoded = cv2.imencode(ext, np.ascontiguousarray(bgr))
    if not ok:
        raise ClogkitError(f"{path}: OpenCV could not encode the image as {ext}")
    with atomic_path(path) as tmp:
        tmp.write_bytes(encoded.tobytes())
    return path
