"""``roboseg resolve``: which part(s) a task needs grasped; prints ``{"parts": [...], "reason": ..., "resolver": ...}``.

Exit code 0 when a part was chosen, 1 when the resolver answered "no part matches" (the JSON says why).
"""

from __future__ import annotations

import json

from roboseg.errors import ConfigError


def _resolve(args) -> int:
    from roboseg.perception.resolver import make_resolver
    from roboseg_app.config import config_from_args

    cfg = config_from_args(args)
    if args.parts is not None:
        parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    elif args.object:
        from roboseg.objects import get_object
        parts = get_object(args.object).part_names
    else:
        raise ConfigError('say which parts to choose from: --parts "part a,part b" or --object NAME')
    resolver = make_resolver(cfg.perception, backend=args.resolver)
    res = resolver.resolve(args.task, parts)
    print(json.dumps(res.to_dict(), indent=2, ensure_ascii=False))
    return 0 if res.matched else 1


def register(sub) -> None:
    p = sub.add_parser("resolve", help="resolve a task sentence to part names of an instance table (JSON)")
    p.add_argument("--task", required=True, help='the task, e.g. "hand the knife to a person"')
    p.add_argument("--parts", help='comma-separated part names of the instance table, e.g. "knife handle,knife blade"')
    p.add_argument("--object", help="take the part names from this library object instead of --parts")
    p.add_argument("--resolver", choices=["offline", "llm"], help="default: perception.resolver.backend")
    p.set_defaults(handler=_resolve)
