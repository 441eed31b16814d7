"""Enable the add-on from a repository checkout inside a running Blender (no install needed).

Usage: ``blender -b scene.blend --python addon/enable_from_repo.py -E WHITTED_RAYCASTER -f 1``
(arguments run in order: the script must come before ``-E``/``-f``/``-a``).
Adds the repository root to ``sys.path``; if this Blender's Python has no numpy (Debian's
blender uses the system Python 3.11 and python3-numpy may be missing), appends the repository's
``.venv`` site-packages when its Python version matches. Then ``addon.register()``.
"""
import glob
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
try:
    import numpy  # noqa: F401
except ImportError:
    tag = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for sp in glob.glob(os.path.join(ROOT, ".venv", "lib", tag, "site-packages")):
        sys.path.append(sp)          # appended: Blender's own modules keep priority
    import numpy  # noqa: F401,E402  (fails clearly if still missing: install python3-numpy)

import addon  # noqa: E402

try:
    addon.register()
except ValueError as e:              # already registered (script run twice)
    print("Whitted Raycaster:", e)
print(f"Whitted Raycaster enabled from {ROOT} (raycast_core: {addon.CORE_SOURCE})", flush=True)
