"""Who may use the service: Host, Origin and token checks, as Jupyter's server does them.

A pure ASGI middleware (``AccessControl``) in front of every route, the web page included:

* **Host** (DNS rebinding): with ``Settings.check_host`` (the default; ``texgraph serve``
  turns it off when bound beyond loopback, where the token protects instead) a request
  whose ``Host`` is not a loopback name or address (``localhost``, ``*.localhost``,
  ``127.0.0.0/8``, ``::1``) or one of ``Settings.allow_hosts`` is refused: 403. A page on
  another domain that re-resolves its name to 127.0.0.1 sends its own name as Host.
* **Origin** (CSRF): a ``POST``/``PUT``/``PATCH``/``DELETE`` whose ``Origin`` header names
  another origin than the one the request was sent to (its scheme and ``Host``) and is not
  in ``Settings.allow_origins`` is refused: 403. Requests without ``Origin`` (curl, Python
  clients, the tests) are not browsers' cross-site requests and pass. CORS headers are sent
  only to ``allow_origins`` (and preflights of other origins get none, so the browser blocks
  them).
* **Token**: with ``Settings.token`` set every request needs it, as
  ``Authorization: Bearer T``, ``X-Texgraph-Token: T``, the ``texgraph_token`` cookie or
  ``?token=T`` (which also sets the cookie, so opening the printed URL logs the browser
  in); compared in constant time; 401 without it.

Refusals are the service's JSON errors ({"error", "problems"}); a refused request never
reaches a route.
"""

from __future__ import annotations

import hmac
import ipaddress
from http.cookies import SimpleCookie
from urllib.parse import parse_qs

from .encode import dumps
from .work import CLIENT

COOKIE = "texgraph_token"
STATE_CHANGING = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def split_host(value: str) -> tuple[str, str]:
    """``"Example.org:8000"`` -> ("example.org", "8000"); ``"[::1]:80"`` -> ("::1", "80")."""
    value = value.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return value, ""
        rest = value[end + 1:]
        return value[1:end], rest[1:] if rest.startswith(":") else ""
    if value.count(":") == 1:
        name, port = value.split(":")
        return name, port
    return value, ""


def is_loopback(name: str) -> bool:
    """Whether a host name (no port) is a loopback name or address."""
    name = name.rstrip(".").lower()
    if name == "localhost" or name.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def client_key(scope) -> str:
    """Who takes a turn in work.WorkPool: the remote address, or for loopback peers (one
    machine's tabs and tools, all one user) the connection, address and port."""
    client = scope.get("client")
    if not client:
        return ""
    host, port = client[0], client[1] if len(client) > 1 else 0
    return f"{host}:{port}" if is_loopback(str(host)) else str(host)


def _headers(scope) -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in scope.get("headers", ()):
        out.setdefault(k.decode("latin-1").lower(), v.decode("latin-1"))
    return out


class AccessControl:
    """The ASGI middleware; ``settings``: server.settings.Settings."""

    def __init__(self, app, settings):
        self.app = app
        self.check_host = settings.check_host
        self.hosts = {split_host(h)[0] for h in settings.allow_hosts}
        self.origins = {o.rstrip("/").lower() for o in settings.allow_origins}
        self.token = settings.token.encode() if settings.token else None

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        CLIENT.set(client_key(scope))  # work.WorkPool's turn-taking
        h = _headers(scope)
        method = scope.get("method", "GET").upper()
        origin = h.get("origin", "").rstrip("/").lower()
        host = h.get("host", "")
        name, _ = split_host(host)
        if self.check_host and not (is_loopback(name) or name in self.hosts):
            return await _refuse(send, 403, "host not allowed", "Host",
                                 f"Host {host!r} is not a loopback name or an --allow-host")
        allowed_origin = bool(origin) and origin in self.origins
        if origin and not allowed_origin and (method in STATE_CHANGING or method == "OPTIONS"):
            scheme = {"ws": "http", "wss": "https"}.get(scope.get("scheme", "http"),
                                                        scope.get("scheme", "http"))
            if origin != f"{scheme}://{host.lower()}":
                return await _refuse(send, 403, "origin not allowed", "Origin",
                                     f"Origin {origin!r} is not this service's own "
                                     "or an --allow-origin")
        if allowed_origin and method == "OPTIONS" and "access-control-request-method" in h:
            return await _preflight(send, origin, h)
        set_cookie = None
        if self.token is not None:
            given, from_query = self._given(scope, h)
            if given is None or not hmac.compare_digest(given.encode(), self.token):
                return await _refuse(send, 401, "token required", "token",
                                     "this service needs its token: open the URL it printed, "
                                     "or send Authorization: Bearer <token>",
                                     [(b"www-authenticate", b'Bearer realm="texgraph"')])
            if from_query:
                set_cookie = (f"{COOKIE}={given}; Path=/; HttpOnly; SameSite=Strict"
                              ).encode("latin-1")
        if not allowed_origin and set_cookie is None:
            return await self.app(scope, receive, send)

        async def send_with(message):
            if message["type"] == "http.response.start":
                extra = []
                if allowed_origin:
                    extra += [(b"access-control-allow-origin", origin.encode("latin-1")),
                              (b"access-control-allow-credentials", b"true"),
                              (b"vary", b"Origin")]
                if set_cookie is not None:
                    extra.append((b"set-cookie", set_cookie))
                message = dict(message, headers=list(message.get("headers", [])) + extra)
            await send(message)
        return await self.app(scope, receive, send_with)

    def _given(self, scope, h) -> tuple[str | None, bool]:
        """The token the request carries and whether it came in the query string."""
        auth = h.get("authorization", "")
        if auth.lower().startswith("bearer "):
            return auth[7:].strip(), False
        if "x-texgraph-token" in h:
            return h["x-texgraph-token"].strip(), False
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        if query.get("token"):
            return query["token"][0], True
        if "cookie" in h:
            jar = SimpleCookie()
            try:
                jar.load(h["cookie"])
            except Exception:  # a malformed Cookie header is no token, not an error
                return None, False
            if COOKIE in jar:
                return jar[COOKIE].value, False
        return None, False


async def _refuse(send, status: int, error: str, field: str, text: str, headers=()):
    body = dumps({"error": error, "problems": [{"node": None, "field": field, "message": text,
                                                "text": f"{field}: {text}"}]})
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()), *headers]})
    await send({"type": "http.response.body", "body": body})


async def _preflight(send, origin: str, h) -> None:
    await send({"type": "http.response.start", "status": 204, "headers": [
        (b"access-control-allow-origin", origin.encode("latin-1")),
        (b"access-control-allow-credentials", b"true"),
        (b"access-control-allow-methods", b"GET, POST, PUT, DELETE, OPTIONS"),
        (b"access-control-allow-headers", h.get("access-control-request-headers",
                                                "content-type").encode("latin-1")),
        (b"access-control-max-age", b"600"), (b"vary", b"Origin")]})
    await send({"type": "http.response.body", "body": b""})
