"""Environment maps and images in and out of files: EXR, Radiance HDR, PNG, JPEG.

The package's one home for files, by job:

* :mod:`~mi_envmap.io.images` - image files as linear RGB (read and write);
* :mod:`~mi_envmap.io.maps` - map files: a parameterization's faces in the image(s) of
  one of its layouts, face-file sets, the header attributes (:func:`read_map`,
  :func:`write_map`);
* :mod:`~mi_envmap.io.validation` - the checks of texels that readers, writers and
  plugins share;
* :mod:`~mi_envmap.io.atomic` - the one atomic writer (:func:`write_atomic` for
  several files all or nothing, :func:`write_bytes_atomic` for one) and the output
  folders of runs (:class:`OutputFolder`).

Everything public is available here too: ``from mi_envmap import io; io.read_map(...)``.
All writes are atomic: each file is written to a temporary file on the same file
system (beside the target, or in the private subfolder of the output folder being
written) and renamed over the target, and a multi-file write renames only once every file is
complete; on any error the temporary files are removed and the targets are untouched.
Every mistake in the input raises :class:`~mi_envmap.errors.InputError`, whose message
names the file and what is wrong.
"""

from __future__ import annotations

from .atomic import (LOCK_FILE, RUN_MANIFEST, OutputFolder, check_output_path, discard_partial_files,
                     write_atomic, write_bytes_atomic)
from .images import (check_replaceable, linear_to_srgb, read_image, read_image_and_header, srgb_to_linear,
                     write_image, written_by_mi_envmap)
from .maps import (HEADER_FACE, HEADER_LAYOUT, HEADER_PARAMETERIZATION, MapFile, ParameterizationMismatch,
                   canonical_layout, face_file_paths, layout_image_shape, layouts_for, map_from_image, pack_layout,
                   read_map, unpack_layout, write_map)
from .validation import check_texels

__all__ = [
    "HEADER_PARAMETERIZATION", "HEADER_LAYOUT", "HEADER_FACE", "MapFile", "ParameterizationMismatch",
    "map_from_image", "layouts_for",
    "canonical_layout", "layout_image_shape", "pack_layout", "unpack_layout", "face_file_paths",
    "read_map", "write_map", "read_image", "read_image_and_header", "write_image", "write_atomic",
    "write_bytes_atomic", "check_output_path", "check_replaceable", "discard_partial_files", "OutputFolder",
    "RUN_MANIFEST", "LOCK_FILE", "written_by_mi_envmap",
    "check_texels", "srgb_to_linear", "linear_to_srgb",
]
