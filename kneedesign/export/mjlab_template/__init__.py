"""Files of the mjlab export that are copied verbatim into `DIR/<name>/` (never imported by kneedesign).

`tasks.py` imports mjlab; `giim.py` imports only torch (kneedesign's tests import it, when torch is
installed, to check it against `kneedesign.stability`).
"""

#: nothing to import: the modules here are copied into the export, not used from this package
__all__: list[str] = []
