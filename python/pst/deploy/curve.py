"""CURVE keys of `pst serve --curve`: written (`create_curve_keys`), checked and loaded
(`curve_keys`), and a socket made a CURVE server admitting only its clients."""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any


def create_curve_keys(directory: str | os.PathLike[str], clients: tuple[str, ...] = ("robot",)) -> None:
    """Write the CURVE keys of `pst serve --curve DIRECTORY`: the server's pair
    (`server.key_secret`, and `server.key`, its public half, for the clients), one pair per
    client name (`<name>.key_secret`: copy it and `server.key` to that client) and the public
    keys of the clients the server admits (`clients/<name>.key`; delete one to shut that
    client out). Secret files are readable by their owner only.

    Raises:
        ValueError: a client name that is no file name of its own (empty, a path, `server`, repeated).
        FileExistsError: a key file of these names exists (keys are never replaced).
    """
    import zmq.auth

    directory = Path(directory)
    names = ("server", *clients)
    for name in clients:
        if not name or name in (".", "..", "server") or "/" in name or os.sep in name or clients.count(name) > 1:
            raise ValueError(f"clients: {name!r} is not a file name of its own (nor 'server', nor repeated)")
    for name in names:
        for path in (
            directory / f"{name}.key",
            directory / f"{name}.key_secret",
            directory / "clients" / f"{name}.key",
        ):
            if path.exists():
                raise FileExistsError(errno.EEXIST, "a CURVE key exists; pst never replaces keys", str(path))
    (directory / "clients").mkdir(parents=True, exist_ok=True)
    for name in names:
        public, secret = (Path(p) for p in zmq.auth.create_certificates(directory, name))
        secret.chmod(0o600)
        if name != "server":
            public.rename(directory / "clients" / public.name)


def curve_keys(directory: Path) -> tuple[bytes, bytes, Path]:
    """The server's (public, secret) key and the directory of admitted clients' keys, checked."""
    if not directory.is_dir():
        raise ValueError(f"--curve: {directory} is not a directory; pst.deploy.create_curve_keys writes one")
    public, secret = _load_key(directory / "server.key_secret", secret=True)
    clients = directory / "clients"
    if not any(clients.glob("*.key")):
        raise ValueError(f"--curve: {clients} holds no client's public key (*.key): no client could connect")
    return public, secret, clients


def _curve_server(context: Any, socket: Any, directory: Path) -> Any:
    """Make `socket` a CURVE server with the keys of `directory` (`create_curve_keys`) and
    start the authenticator that admits only the clients of `directory/clients`."""
    from zmq.auth.thread import ThreadAuthenticator

    public, secret, clients = curve_keys(directory)
    authenticator = ThreadAuthenticator(context)
    authenticator.start()
    authenticator.configure_curve(domain="*", location=str(clients))
    socket.curve_secretkey, socket.curve_publickey, socket.curve_server = secret, public, True
    return authenticator


def _load_key(path: Path, *, secret: bool) -> tuple[bytes, bytes]:
    """(public, secret) of a key file; the secret is empty for a public key file."""
    import zmq.auth

    what = "a secret key file (*.key_secret)" if secret else "a public key file (*.key)"
    if not path.is_file():
        raise ValueError(f"{path}: not a file; expected {what} (pst.deploy.create_curve_keys)")
    try:
        public, private = zmq.auth.load_certificate(path)
    except (OSError, ValueError, UnicodeDecodeError):
        raise ValueError(f"{path}: not {what}") from None
    if secret and not private:
        raise ValueError(f"{path}: holds no secret key; expected {what}")
    return public, private or b""
