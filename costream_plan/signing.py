"""Optional Ed25519 signatures over a plan's sha256, for labs where plans pass review.

The hash proves a plan was not edited without resealing; a signature proves *who* sealed
it. ``costream keygen KEY`` writes an Ed25519 key pair (``KEY``: PKCS#8 PEM, mode 0600;
``KEY.pub``: SubjectPublicKeyInfo PEM); ``costream compile --sign KEY`` writes a detached
signature ``<plan>.sig`` beside the plan; ``costream run --require-signature KEY.pub``
refuses a plan without a valid signature by that key. The signed message is the ASCII
``costream-plan-signature/1:<plan_sha256>``, so a signature binds exactly one plan content.

Uses the ``cryptography`` package (``pip install costream[sign]``), imported only here.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
from pathlib import Path

from costream_plan.errors import PlanError

SIGNATURE_FORMAT = "costream-plan-signature/1"


def _crypto():  # type: ignore[no-untyped-def]
    try:
        from cryptography.hazmat.primitives import serialization
        from cryptography.hazmat.primitives.asymmetric import ed25519
    except ImportError:
        raise PlanError(
            "signature",
            "plan signatures need the 'cryptography' package: pip install 'costream[sign]'",
        ) from None
    return serialization, ed25519


def signature_path(plan_path: Path) -> Path:
    return Path(str(plan_path) + ".sig")


def _message(plan_sha256: str) -> bytes:
    return f"{SIGNATURE_FORMAT}:{plan_sha256}".encode("ascii")


def generate_keypair(key_path: Path) -> tuple[Path, Path]:
    """Write a new private key (0600) and ``<key>.pub``; refuse to overwrite either."""
    serialization, ed25519 = _crypto()
    key_path = Path(key_path)
    pub_path = Path(str(key_path) + ".pub")
    for p in (key_path, pub_path):
        if os.path.lexists(p):
            raise PlanError("exists", f"{p}: already exists; not overwriting a key")
    key = ed25519.Ed25519PrivateKey.generate()
    priv = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    pub = key.public_key().public_bytes(
        serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
    )
    from costream_plan.safe_io import SafeIOError, check_output_path, write_bytes_atomic

    try:  # the safe writer: no link followed, no read-only or missing folder, atomic files
        for p, what in ((key_path, "private key"), (pub_path, "public key")):
            check_output_path(p, what=what)
        write_bytes_atomic(key_path, priv, what="private key", mode=0o600)
        try:
            write_bytes_atomic(pub_path, pub, what="public key")
        except SafeIOError:
            key_path.unlink(missing_ok=True)  # nothing written when the command fails
            raise
    except SafeIOError as e:
        raise PlanError("io", str(e)) from None
    return key_path, pub_path


def _read_key_file(path: Path, what: str) -> bytes:
    from costream_plan.io import read_text_capped

    try:
        return read_text_capped(Path(path), what, max_bytes=64 * 1024).encode("ascii")
    except UnicodeEncodeError:
        raise PlanError("signature", f"{path}: not a PEM {what}") from None


def sign_plan(plan_sha256: str, key_path: Path) -> str:
    """The detached signature file's text for a plan with this hash."""
    serialization, ed25519 = _crypto()
    try:
        key = serialization.load_pem_private_key(_read_key_file(key_path, "private key"), None)
    except (ValueError, TypeError) as e:
        raise PlanError("signature", f"{key_path}: not a usable private key ({e})") from None
    if not isinstance(key, ed25519.Ed25519PrivateKey):
        raise PlanError("signature", f"{key_path}: not an Ed25519 private key")
    pub = key.public_key().public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    sig = key.sign(_message(plan_sha256))
    return (
        json.dumps(
            {
                "format": SIGNATURE_FORMAT,
                "algorithm": "ed25519",
                "plan_sha256": plan_sha256,
                "public_key_sha256": hashlib.sha256(pub).hexdigest(),
                "signature": base64.b64encode(sig).decode("ascii"),
            },
            indent=2,
            sort_keys=True,
        )
        + "\n"
    )


def verify_signature(plan_sha256: str, sig_path: Path, public_key_path: Path) -> None:
    """Raise :class:`PlanError` unless ``sig_path`` holds a valid signature of this plan
    by the key in ``public_key_path``."""
    from costream_plan.io import read_text_capped

    serialization, ed25519 = _crypto()
    try:
        pub = serialization.load_pem_public_key(_read_key_file(public_key_path, "public key"))
    except (ValueError, TypeError) as e:
        raise PlanError("signature", f"{public_key_path}: not a usable public key ({e})") from None
    if not isinstance(pub, ed25519.Ed25519PublicKey):
        raise PlanError("signature", f"{public_key_path}: not an Ed25519 public key")
    try:
        text = read_text_capped(Path(sig_path), "signature", max_bytes=64 * 1024)
    except PlanError as e:
        if e.reason == "missing":
            raise PlanError(
                "signature",
                f"{sig_path}: no signature beside the plan, and one is required "
                "(sign it with `costream compile --sign KEY`)",
            ) from None
        raise
    try:
        d = json.loads(text)
        sig = base64.b64decode(d["signature"], validate=True)
        assert d["format"] == SIGNATURE_FORMAT and d["algorithm"] == "ed25519"
    except (ValueError, KeyError, TypeError, AssertionError):
        raise PlanError("signature", f"{sig_path}: not a CoStream plan signature") from None
    if d.get("plan_sha256") != plan_sha256:
        raise PlanError(
            "signature",
            f"{sig_path}: signs plan {str(d.get('plan_sha256'))[:12]}…, not this plan "
            f"({plan_sha256[:12]}…)",
        )
    from cryptography.exceptions import InvalidSignature

    try:
        pub.verify(sig, _message(plan_sha256))
    except InvalidSignature:
        raise PlanError(
            "signature", f"{sig_path}: the signature is not valid for the key {public_key_path}"
        ) from None
