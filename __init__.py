"""SATF Hair: hair curves shaded in EEVEE by layered shell textures (Xu et al., EGSR 2006).

The extension's entry point: registers the operators and panels in order and
unregisters them in reverse. Errors propagate; nothing is swallowed.
"""

from . import operators, panels

_MODULES = (operators, panels)


def register():
    for module in _MODULES:
        module.register()


def unregister():
    for module in reversed(_MODULES):
        module.unregister()
