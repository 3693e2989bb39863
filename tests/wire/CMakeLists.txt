# Tests for mugshot::wire (owned by its implementer).
# wire_codec_test stays PCL-free like the library (it can also be built under
# MUGSHOT_SANITIZE quickly); libtiff and zstd are linked only to read the
# Kinect TIFF frames and to craft hostile zstd frames.
mugshot_add_test(wire_codec_test SOURCES wire_codec_test.cc wire_golden_test.cc
  LIBS mugshot::wire PkgConfig::TIFF PkgConfig::ZSTD LABELS wire)
# mugshot.v1's field numbers, types and methods against the committed schema.
mugshot_add_test(proto_compat_test SOURCES proto_compat_test.cc
  LIBS mugshot::proto LABELS wire)
# The organized-PCD round trips need PCL only to load the files, so they link
# just pcl_io (the full mugshot::pcl set drags in FLANN's hdf5 link flags).
mugshot_add_test(wire_pcd_test SOURCES wire_pcd_test.cc
  LIBS mugshot::wire pcl_io pcl_common PkgConfig::TIFF LABELS wire)
