"""The shared session key of the rig protocol: created by flexlink, readable by its owner only.

The key is 32 random bytes (``secrets.token_bytes``) stored as 64 hex digits in a
file created with mode 0600 (``O_CREAT | O_EXCL``, so an existing file is never
overwritten). Both sides read the same file: ``flexlink emulate`` creates it if it is
missing, ``flexlink run`` only reads it. A key file that other users can read or
write is refused, as is one that does not hold exactly 64 hex digits. The key is
never sent: packets carry an HMAC tag made with it (``packets.tag``).

Default location: ``$FLEXLINK_KEY_FILE``, else ``~/.config/flexlink/rig.key``.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

KEY_BYTES = 32
ENV = "FLEXLINK_KEY_FILE"


def default_key_path() -> Path:
    env = os.environ.get(ENV)
    if env:
        return Path(env)
    return Path.home() / ".config" / "flexlink" / "rig.key"


def create_key(path: str | os.PathLike[str]) -> bytes:
    """Write a new random key to ``path`` (mode 0600); ``FileExistsError`` if it exists."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    key = secrets.token_bytes(KEY_BYTES)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.fchmod(fd, 0o600)  # regardless of the umask
        os.write(fd, key.hex().encode() + b"\n")
    finally:
        os.close(fd)
    return key


def load_key(path: str | os.PathLike[str]) -> bytes:
    """The key in ``path``; ``ValueError`` naming the file if it is missing, shared or malformed."""
    path = Path(path)
    try:
        info = path.stat()
        text = path.read_text().strip()
    except FileNotFoundError:
        raise ValueError(
            f"key file {path}: not found; start `flexlink emulate` once (it creates the key) or pass --key FILE"
        ) from None
    except OSError as exc:
        raise ValueError(f"key file {path}: cannot read it ({exc.strerror})") from None
    if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"key file {path}: readable by other users (mode {stat.filemode(info.st_mode)}); chmod 600 it")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ValueError(f"key file {path}: must hold {2 * KEY_BYTES} hex digits; delete it to make a new one")
    return key


def load_or_create_key(path: str | os.PathLike[str]) -> tuple[bytes, bool]:
    """The key in ``path``, created first if the file does not exist; ``(key, created)``."""
    try:
        return create_key(path), True
    except FileExistsError:
        return load_key(path), False
