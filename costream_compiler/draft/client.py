"""A chat model behind any OpenAI-compatible endpoint (``pip install costream[llm]``).

Hosted APIs and local servers (vLLM, llama.cpp's server, Ollama) alike, through the
``openai`` client package. The key comes from the environment only
(``COSTREAM_LLM_API_KEY``, else ``OPENAI_API_KEY``); it is never written to the run folder,
the transcript or a log. A local server needs none (a placeholder is sent).

Structured output is asked for first: ``response_format`` with the task file's JSON Schema
(``json_schema``, not strict: the schema has open parameter maps). A server that rejects it
(HTTP 400/404/422/501 on that request) is asked again in plain text, and the client
remembers that for the rounds that follow.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit, urlunsplit

KEY_VARIABLES = ("COSTREAM_LLM_API_KEY", "OPENAI_API_KEY")
#: what a server that needs no key is sent (vLLM's and llama.cpp's convention)
NO_KEY = "EMPTY"


class ModelError(Exception):
    """The model could not be asked (no client package, no key, unreachable, refused)."""


@dataclass
class Completion:
    """One answer: its text, the tokens it cost (``None`` when the server does not say)
    and whether it was asked for as structured output."""

    text: str
    prompt_tokens: int | None
    completion_tokens: int | None
    structured: bool
    finish_reason: str | None


def api_key_from_environment(base_url: str | None) -> str:
    """The key from the environment; a placeholder for a server named by ``base_url``
    (a local one needs none); :class:`ModelError` for the default hosted API without one."""
    for name in KEY_VARIABLES:
        if os.environ.get(name):
            return os.environ[name]
    if base_url:
        return NO_KEY
    raise ModelError(
        "no API key: set COSTREAM_LLM_API_KEY or OPENAI_API_KEY in the environment, or give "
        "--base-url for a local server that needs none"
    )


def public_url(url: str | None) -> str | None:
    """``url`` without any user:password part, for the transcript."""
    if not url:
        return url
    parts = urlsplit(url)
    host = parts.hostname or ""
    netloc = host + (f":{parts.port}" if parts.port else "")
    return urlunsplit((parts.scheme, netloc, parts.path, "", ""))


def _rejects_structured(err: Exception) -> bool:
    import openai

    return isinstance(err, openai.APIStatusError) and err.status_code in (400, 404, 422, 501)


class ChatModel:
    """``complete(messages)`` against one model; ``close()`` when done."""

    def __init__(
        self,
        model: str,
        base_url: str | None = None,
        *,
        schema: dict[str, Any] | None = None,
        timeout_s: float = 120.0,
        max_reply_tokens: int = 4096,
        temperature: float | None = 0.0,
    ) -> None:
        try:
            import openai
        except ImportError:
            raise ModelError(
                "costream draft needs the 'openai' client package: pip install 'costream[llm]'"
            ) from None
        self.model = model
        self.base_url = base_url
        self.schema = schema
        self.structured = schema is not None
        self.max_reply_tokens = max_reply_tokens
        self.temperature = temperature
        self._client = openai.OpenAI(
            api_key=api_key_from_environment(base_url),
            base_url=base_url or None,
            timeout=timeout_s,
            max_retries=1,
        )

    def close(self) -> None:
        self._client.close()

    def __enter__(self) -> ChatModel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _request(self, messages: list[dict[str, str]], structured: bool) -> Any:
        kwargs: dict[str, Any] = {"max_tokens": self.max_reply_tokens}
        if self.temperature is not None:
            kwargs["temperature"] = self.temperature
        if structured and self.schema is not None:
            kwargs["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": "costream_task", "schema": self.schema, "strict": False},
            }
        return self._client.chat.completions.create(
            model=self.model,
            messages=messages,
            **kwargs,  # type: ignore[arg-type]
        )

    def complete(self, messages: list[dict[str, str]]) -> Completion:
        """One chat completion; falls back to plain text once if structured output is
        refused. Raises :class:`ModelError` when the server cannot be asked at all."""
        import openai

        try:
            try:
                resp = self._request(messages, self.structured)
            except openai.APIStatusError as e:
                if not (self.structured and _rejects_structured(e)):
                    raise
                self.structured = False  # this server: plain text from now on
                resp = self._request(messages, False)
        except openai.APIConnectionError as e:
            where = public_url(self.base_url) or "the OpenAI API"
            raise ModelError(f"cannot reach the model at {where}: {e}") from None
        except openai.APIStatusError as e:
            raise ModelError(
                f"the model server refused the request (HTTP {e.status_code}): {e.message}"
            ) from None
        if not resp.choices:
            raise ModelError("the model server answered with no choices")
        choice = resp.choices[0]
        usage = resp.usage
        return Completion(
            text=choice.message.content or "",
            prompt_tokens=getattr(usage, "prompt_tokens", None) if usage else None,
            completion_tokens=getattr(usage, "completion_tokens", None) if usage else None,
            structured=self.structured,
            finish_reason=choice.finish_reason,
        )
