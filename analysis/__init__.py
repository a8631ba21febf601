"""Research analyses on top of the package, not shipped with it: ``python -m analysis.NAME`` from the
repository root. They import the installed ``geomagnav``; nothing in ``geomagnav`` imports them."""
