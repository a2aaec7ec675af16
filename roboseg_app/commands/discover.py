"""``roboseg discover``: part discovery on one image; prints the validated JSON.

Retries and falls back as in a run (``perception.discovery.attempts`` / ``fallback_parts`` / ``cache_file``).
The rationale (``_cot``) goes to the log, not to the printed JSON.
"""

from __future__ import annotations

import json

from roboseg.errors import ConfigError


def _split(text: str | None) -> list[str] | None:
    if text is None:
        return None
    return [p.strip() for p in text.split(",") if p.strip()]


def _discover(args) -> int:
    from roboseg.perception.discovery import make_discoverer
    from roboseg.perception.discovery_fallback import discover_with_fallback
    from roboseg.perception.image_io import load_image_rgb
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    dcfg = cfg.perception.discovery
    backend = args.backend or dcfg.backend
    parts = _split(args.parts)
    if backend == "openai" and not args.image:
        raise ConfigError("the openai backend needs an image: pass --image PATH (PNG or JPEG)")
    if backend == "sim" and not args.object:
        raise ConfigError("the sim backend needs the object in view: pass --object NAME (see `roboseg sim objects`)")
    if backend == "fixed" and not (parts or dcfg.fixed.parts):
        raise ConfigError("the fixed backend needs parts: pass --parts \"part a,part b\" or set "
                          "perception.discovery.fixed.parts")
    image = load_image_rgb(args.image) if args.image else None
    discoverer = make_discoverer(dcfg, backend=backend, seed=cfg.seed, object_spec=args.object,
                                 parts=parts if backend == "fixed" else None, object_name=args.object)
    fallback = parts if (parts and backend != "fixed") else dcfg.fallback_parts
    result = discover_with_fallback(discoverer, image, hint=args.object,
                                    attempts=args.attempts or dcfg.attempts, fallback_parts=fallback,
                                    fallback_object=dcfg.fallback_object,
                                    cache_file=None if args.no_cache else dcfg.cache_file,
                                    max_parts=dcfg.max_parts)
    print(json.dumps(result.to_dict(), indent=2))
    return 0


def register(sub) -> None:
    p = sub.add_parser("discover", help="name the object in an image and its 1-3 functional parts (JSON)")
    p.add_argument("--image", help="RGB image (PNG/JPEG) of the first view; required for --backend openai")
    p.add_argument("--backend", choices=["openai", "sim", "fixed"],
                   help="discoverer (default: perception.discovery.backend)")
    p.add_argument("--object", help="object name: the library object for sim, a hint for openai, the name that "
                                    "completes bare part names for fixed")
    p.add_argument("--parts", help='comma-separated part names: the answer of --backend fixed; the fallback list '
                                   'for the other backends')
    p.add_argument("--attempts", type=int, help="tries before falling back (default: perception.discovery.attempts)")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the last-good-answer cache")
    p.set_defaults(handler=_discover)
