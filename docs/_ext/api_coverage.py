"""Two checks and one rule the build keeps, so that ``make test`` (``-W``) catches drift:

* every public name of the package (``sb3_davnav.__all__``) has an entry in the API
  reference: an autodoc directive that documents it where it is defined (``DAVNavPPO`` as
  ``sb3_davnav.algorithms.ppo.DAVNavPPO``...) or under ``sb3_davnav`` itself. A name added
  to ``__all__`` without a page, or a page whose target was renamed, is a warning, so an
  error under ``-W``;
* a Markdown link to a folder of the source tree (``[ablations/](ablations/)`` in
  learning.md: folders are not pages and the site does not copy them) becomes the folder's
  path in the checkout, ``docs/ablations/``, as literal text, instead of a dead link. Only
  folders that exist: a link to a missing one stays a warning.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

from docutils import nodes
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.environment import BuildEnvironment
from sphinx.transforms.post_transforms import SphinxPostTransform
from sphinx.util import logging

LOGGER = logging.getLogger(__name__)


def _documented_paths(package: Any, name: str) -> set[str]:
    """The dotted paths under which the public name ``name`` may be documented: under the
    package, where it is defined, or the module the package loads it from (``_LAZY``: a
    module, or a (module, name there) pair)."""
    paths = {f"{package.__name__}.{name}"}
    value = getattr(package, name)
    module, qualname = getattr(value, "__module__", None), getattr(value, "__qualname__", None)
    if isinstance(module, str) and isinstance(qualname, str) and "." not in qualname:
        paths.add(f"{module}.{qualname}")
    source = getattr(package, "_LAZY", {}).get(name)
    if isinstance(source, str):
        paths.add(f"{source}.{name}")
    elif isinstance(source, tuple) and len(source) == 2:
        paths.add(f"{source[0]}.{source[1]}")
    return paths


def check_public_names(app: Sphinx, env: BuildEnvironment) -> None:
    """Warn for each name of ``sb3_davnav.__all__`` that no page documents."""
    package = importlib.import_module(app.config.api_coverage_package)
    documented = set(env.get_domain("py").objects)  # type: ignore[attr-defined]
    for name in package.__all__:
        paths = _documented_paths(package, name)
        if not paths & documented:
            LOGGER.warning("public name %s.%s has no entry in the API reference (document it as one of: %s)",
                           package.__name__, name, ", ".join(sorted(paths)), type="api_coverage")


class FolderLinks(SphinxPostTransform):
    """Turns a Markdown link to an existing folder of the source tree into its path."""

    default_priority = 8  # before myst's resolver (9), which would warn about it

    def run(self, **kwargs: Any) -> None:
        docs = Path(self.env.srcdir)
        repo = docs.parent
        for node in list(self.document.findall(addnodes.pending_xref)):
            target = node.get("reftarget", "")
            if node.get("reftype") != "myst" or not target.endswith("/"):
                continue
            folder = (docs / Path(self.env.doc2path(node.get("refdoc", self.env.docname))).parent / target).resolve()
            if not folder.is_dir():
                continue  # myst warns about it
            path = folder.relative_to(repo).as_posix() + "/"
            node.replace_self(nodes.literal(path, path))


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_config_value("api_coverage_package", "sb3_davnav", "env")
    app.connect("env-check-consistency", check_public_names)
    app.add_post_transform(FolderLinks)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
