"""C export of the two-stage controller and its safety supervisor (``export_c``)."""

from flexlink.export.c_export import ExportedFiles, export_c

__all__ = ["ExportedFiles", "export_c"]
