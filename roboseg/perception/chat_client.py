"""Minimal client for an OpenAI-compatible chat-completions endpoint (vLLM, SGLang, Ollama, DashScope).

Standard library only (``urllib``): POST ``{base_url}/chat/completions`` with a JSON body, bearer key from an
environment variable named in config (never logged), a socket timeout, and retries with exponential backoff on
transient failures (HTTP 5xx / 429, timeouts, connection errors). 401/403 and other 4xx fail at once with a message
saying what to fix.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import time
import urllib.error
import urllib.request
from collections.abc import Callable

from roboseg.errors import (
    EndpointAuthError,
    EndpointError,
    EndpointTimeoutError,
    EndpointUnavailableError,
)
from roboseg.perception.config import EndpointConfig

log = logging.getLogger(__name__)

_RETRY_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504})
_BODY_EXCERPT_CHARS = 300


def _is_connection_refused(exc: BaseException) -> bool:
    """Nothing listens there: refused, host unreachable, or a host name that does not resolve."""
    reason = getattr(exc, "reason", exc)
    if isinstance(reason, (ConnectionRefusedError, socket.gaierror)):
        return True
    return isinstance(reason, OSError) and reason.errno in (errno.ECONNREFUSED, errno.EHOSTUNREACH,
                                                            errno.ENETUNREACH)


def _is_timeout(exc: BaseException) -> bool:
    reason = getattr(exc, "reason", exc)
    return isinstance(reason, (TimeoutError, socket.timeout))


class ChatClient:
    """One chat endpoint. ``chat(messages)`` returns the assistant message text of the first choice."""

    def __init__(self, cfg: EndpointConfig, *, sleep: Callable[[float], None] = time.sleep):
        self.cfg = cfg
        self.url = cfg.base_url.rstrip("/") + "/chat/completions"
        self._sleep = sleep

    def _api_key(self) -> str | None:
        key = os.environ.get(self.cfg.api_key_env, "").strip() if self.cfg.api_key_env else ""
        return key or None

    def _request(self, body: bytes) -> dict:
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        key = self._api_key()
        if key:
            headers["Authorization"] = f"Bearer {key}"
        req = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
        with urllib.request.urlopen(req, timeout=self.cfg.timeout_s) as resp:
            payload = resp.read()
        try:
            return json.loads(payload)
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise EndpointError(self.url, f"answer is not JSON: {payload[:_BODY_EXCERPT_CHARS]!r}") from None

    def chat(self, messages: list[dict], **params) -> str:
        """Send ``messages`` (OpenAI format) and return the first choice's text.

        ``params`` are merged into the request body (e.g. ``response_format``). Raises EndpointAuthError (401/403),
        EndpointUnavailableError (nothing listening), EndpointTimeoutError, or EndpointError once retries run out.
        """
        body = {"model": self.cfg.model, "messages": messages, "temperature": self.cfg.temperature,
                "max_tokens": self.cfg.max_tokens, "stream": False, **params}
        data = json.dumps(body).encode()
        attempts = self.cfg.max_retries + 1
        last: EndpointError | None = None
        for attempt in range(attempts):
            if attempt:
                wait = self.cfg.backoff_s * self.cfg.backoff_factor ** (attempt - 1)
                log.warning("retrying %s in %.2f s (attempt %d/%d) after: %s", self.url, wait, attempt + 1,
                            attempts, last.reason if last else "?")
                self._sleep(wait)
            t0 = time.monotonic()
            try:
                answer = self._request(data)
            except urllib.error.HTTPError as exc:
                detail = exc.read()[:_BODY_EXCERPT_CHARS].decode("utf-8", "replace")
                if exc.code in (401, 403):
                    raise EndpointAuthError(self.url, exc.code, self.cfg.api_key_env,
                                            self._api_key() is not None) from None
                last = EndpointError(self.url, f"HTTP {exc.code}: {detail.strip() or exc.reason}")
                if exc.code == 404:
                    last = EndpointError(self.url, f"HTTP 404 (check that base_url ends in /v1 and that model "
                                                   f"{self.cfg.model!r} is served): {detail.strip()}")
                if exc.code not in _RETRY_STATUS:
                    raise last from None
                continue
            except urllib.error.URLError as exc:
                if _is_timeout(exc):
                    last = EndpointTimeoutError(self.url, f"no answer within {self.cfg.timeout_s:g} s")
                elif _is_connection_refused(exc):
                    last = EndpointUnavailableError(self.cfg.base_url, str(getattr(exc, "reason", exc)))
                else:
                    last = EndpointError(self.url, f"connection failed: {getattr(exc, 'reason', exc)}")
                continue
            except (TimeoutError, socket.timeout):
                last = EndpointTimeoutError(self.url, f"no answer within {self.cfg.timeout_s:g} s")
                continue
            except (ConnectionError, OSError) as exc:  # reset mid-answer, remote closed
                if _is_connection_refused(exc):
                    last = EndpointUnavailableError(self.cfg.base_url, str(exc))
                else:
                    last = EndpointError(self.url, f"connection failed: {exc}")
                continue
            log.debug("chat answer from %s (model %s) in %.2f s", self.url, self.cfg.model, time.monotonic() - t0)
            return _message_text(answer, self.url)
        assert last is not None
        if attempts > 1:
            last.args = (f"{last.args[0]} (after {attempts} attempts)",)
        raise last


def _message_text(answer: dict, url: str) -> str:
    """The text of ``choices[0].message.content`` (string, or a list of text parts)."""
    try:
        content = answer["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise EndpointError(url, f"malformed chat-completions answer: {str(answer)[:_BODY_EXCERPT_CHARS]}") from None
    if isinstance(content, list):
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    if content is None:
        content = ""
    if not isinstance(content, str):
        raise EndpointError(url, f"message content is {type(content).__name__}, expected text")
    return content
