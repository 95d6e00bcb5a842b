"""
The C allocator's policy for frame-sized buffers: keep freed memory for reuse.

Every frame allocates and frees the same few dozen arrays (intensity, pyramid
levels, the Horn-Schunck coefficients and scratch flow, the warped frame, the
mask). Under glibc's default policy an array over ``M_MMAP_THRESHOLD`` (128
KiB, raised on the fly up to the size of the last freed block) is handed back
to the kernel when it is freed, through ``munmap`` or by trimming the top of
the heap beyond ``M_TRIM_THRESHOLD``; the next frame's array of the same size
then faults in every 4 KiB page again, and the kernel zeroes each. On the
virtual machines this package is developed on a fault costs about 3 us: at
1280x720 one Horn-Schunck pyramid call faulted 5 400 pages, 16 of its 45 ms.

:func:`keep_freed_memory` sets both thresholds once per process (glibc's
``mallopt``), so blocks up to ``mmap_threshold`` come from the heap and the
freed heap is kept: a process's resident memory stays at its peak per frame
instead of being returned and faulted in again thirty times a second.
glibc's own settings in the environment (``MALLOC_MMAP_THRESHOLD_``,
``MALLOC_TRIM_THRESHOLD_``, ``glibc.malloc.*`` in ``GLIBC_TUNABLES``) take
precedence, and ``VSPEED_MALLOC=system`` leaves the C library's policy as it
is (to give memory back between frames, or to measure the difference); then
nothing is changed. On a C library without ``mallopt`` (musl, macOS,
Windows) it does nothing.
"""

import ctypes
import os
import sys

#: mallopt parameter numbers from glibc's <malloc.h>.
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3

#: Largest value glibc accepts for M_MMAP_THRESHOLD on 64-bit systems
#: (HEAP_MAX_SIZE / 2): a 2-channel float32 flow of 1920x1080 is 16 MiB.
DEFAULT_MMAP_THRESHOLD = 32 * 1024 * 1024
#: Freed heap kept before trimming: far above a frame's working set.
DEFAULT_TRIM_THRESHOLD = 1024 * 1024 * 1024

#: Environment variables through which glibc reads the same settings.
ENVIRONMENT_SETTINGS = ('MALLOC_MMAP_THRESHOLD_', 'MALLOC_TRIM_THRESHOLD_')
#: ``glibc.malloc.*`` tunables in this variable are glibc's settings too.
TUNABLES = 'GLIBC_TUNABLES'
#: ``VSPEED_MALLOC=system``: leave the C library's policy as it is (``keep``: the default).
OPT_OUT = 'VSPEED_MALLOC'


def environment_sets_policy(environ: dict[str, str] | None = None) -> bool:
    """
    Tell whether the environment chooses the allocator's policy itself.

    Parameters
    ----------
    environ : dict, optional
        The environment (default ``os.environ``).

    Returns
    -------
    bool
        True for glibc's malloc variables or tunables, or ``VSPEED_MALLOC=system``.

    """
    environ = os.environ if environ is None else environ
    return (any(name in environ for name in ENVIRONMENT_SETTINGS)
            or 'glibc.malloc.' in environ.get(TUNABLES, '')
            or environ.get(OPT_OUT, '').strip().lower() == 'system')


def _check_opt_out(environ: dict[str, str]) -> None:
    """Warn on stderr about a ``VSPEED_MALLOC`` value other than ``keep`` or ``system``."""
    value = environ.get(OPT_OUT)
    if value is not None and value.strip().lower() not in ('keep', 'system'):
        print(f"{OPT_OUT}={value!r}: expected 'keep' or 'system'; freed memory is kept",
              file=sys.stderr)


def _mallopt():
    """Return glibc's ``mallopt`` function, or None without one."""
    try:
        # The interpreter's own symbols include its C library's (no search
        # for the library file, which spawns ldconfig).
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return None
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return mallopt


def keep_freed_memory(mmap_threshold: int = DEFAULT_MMAP_THRESHOLD,
                      trim_threshold: int = DEFAULT_TRIM_THRESHOLD) -> bool:
    """
    Make the C allocator reuse freed frame-sized blocks instead of returning them.

    Parameters
    ----------
    mmap_threshold : int, optional
        Blocks up to this many bytes come from the heap, not from their own
        ``mmap`` (which ``free`` unmaps).
    trim_threshold : int, optional
        Free bytes at the top of the heap kept before it is trimmed.

    Returns
    -------
    bool
        True when both settings were applied; False when the environment
        chooses the policy (:func:`environment_sets_policy`; left as it is)
        or the C library has no ``mallopt``.

    """
    _check_opt_out(os.environ)
    if environment_sets_policy():
        return False
    mallopt = _mallopt()
    if mallopt is None:
        return False
    # mallopt returns 1 on success, 0 for a value it refuses.
    return bool(mallopt(M_MMAP_THRESHOLD, mmap_threshold)
                and mallopt(M_TRIM_THRESHOLD, trim_threshold))
