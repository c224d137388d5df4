"""Exports of identified models for model-based controllers and other tools.

- ``json`` (:mod:`mfid.export.document`): a consumer document for any model.
- ``urdf`` (:mod:`mfid.export.urdf`): physical models as URDF plus a friction sidecar; ``load_urdf`` reads
  both back as a model.
- ``mjcf`` (:mod:`mfid.export.mjcf`): physical models for MuJoCo.
- ``c`` (:mod:`mfid.export.c_header`): a dependency-free C99 header for physical and dynamics-informed models.

``export_model(model, path, fmt, force=False)`` dispatches on ``FORMATS`` (name -> one-line description).
"""

from mfid.export.c_header import c_header_text, export_c
from mfid.export.document import export_document, export_json
from mfid.export.formats import FORMATS, export_model
from mfid.export.mjcf import export_mjcf, mjcf_text
from mfid.export.tree import Body, body_tree
from mfid.export.urdf import export_urdf, friction_sidecar_path, load_friction_sidecar, load_urdf

__all__ = ["FORMATS", "export_model", "export_urdf", "export_mjcf", "export_c", "export_json", "load_urdf",
           "friction_sidecar_path", "load_friction_sidecar", "export_document", "c_header_text", "mjcf_text",
           "Body", "body_tree"]
