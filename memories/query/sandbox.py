"""Shut a SPARQL worker process off the network, so no query can make the server call out.

oxigraph answers `SERVICE <iri>` with an HTTP request from native code, which no Python-level
hook can stop; the screen (`memories.query.sparql_screen`) refuses such queries, and this is the
floor under it should two parsers ever disagree. The worker installs a seccomp filter through
libseccomp's public C API (`seccomp_init`, `seccomp_rule_add`, `seccomp_load`; the library apt
itself depends on) right after its imports: from then on `socket` (any family), `connect`,
`bind`, `listen`, `io_uring_setup` and `execve` fail with EPERM in every thread of the process. The
worker keeps talking to its parent over the socket pair it inherited, which needs none of them.

Without libseccomp or seccomp in the kernel the worker does not start (`SandboxUnavailable`):
it fails closed rather than serve queries that could reach the network.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno

#: system calls a worker never needs and a remote request would
BLOCKED = ("socket", "socketpair", "connect", "bind", "listen", "io_uring_setup", "execve", "execveat")
SCMP_ACT_ALLOW = 0x7FFF0000
SCMP_FLTATR_CTL_TSYNC = 4  # libseccomp's enum scmp_filter_attr: apply to every thread


class SandboxUnavailable(RuntimeError):
    """The filter could not be installed (no libseccomp, no seccomp in the kernel)."""


def scmp_act_errno(code: int) -> int:
    return 0x00050000 | (code & 0x0000FFFF)


def _library() -> ctypes.CDLL:
    name = ctypes.util.find_library("seccomp") or "libseccomp.so.2"
    try:
        lib = ctypes.CDLL(name, use_errno=True)
    except OSError as exc:
        raise SandboxUnavailable(f"libseccomp is not installed ({exc})") from None
    lib.seccomp_init.restype = ctypes.c_void_p
    lib.seccomp_init.argtypes = [ctypes.c_uint32]
    lib.seccomp_syscall_resolve_name.restype = ctypes.c_int
    lib.seccomp_syscall_resolve_name.argtypes = [ctypes.c_char_p]
    lib.seccomp_rule_add.restype = ctypes.c_int  # variadic: the four fixed arguments, no comparisons
    lib.seccomp_rule_add.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint]
    lib.seccomp_attr_set.restype = ctypes.c_int
    lib.seccomp_load.restype = ctypes.c_int
    lib.seccomp_attr_set.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32]
    lib.seccomp_load.argtypes = [ctypes.c_void_p]
    lib.seccomp_release.argtypes = [ctypes.c_void_p]
    return lib


def _check(result: int, what: str) -> None:
    if result < 0:
        raise SandboxUnavailable(f"{what} failed: {errno.errorcode.get(-result, -result)}")


def confine() -> None:
    """Install the filter on this process (irreversible); `SandboxUnavailable` when it cannot."""
    lib = _library()
    raw = lib.seccomp_init(SCMP_ACT_ALLOW)
    if not raw:
        raise SandboxUnavailable("seccomp_init failed")
    ctx = ctypes.c_void_p(raw)
    try:
        _check(lib.seccomp_attr_set(ctx, SCMP_FLTATR_CTL_TSYNC, 1), "seccomp_attr_set(TSYNC)")
        deny = scmp_act_errno(errno.EPERM)
        for name in BLOCKED:
            number = lib.seccomp_syscall_resolve_name(name.encode())
            if number < 0:  # not a system call on this architecture (the others still hold)
                continue
            _check(lib.seccomp_rule_add(ctx, deny, number, 0), f"rule for {name}")
        _check(lib.seccomp_load(ctx), "seccomp_load")
    finally:
        lib.seccomp_release(ctx)
