"""Emitters of the DEPLOY directory: ``netx`` (backbone.net), ``onnx`` (host.onnx), ``nir``
(backbone.nir), ``manifest`` (manifest.json), ``report`` (report.md). Each writes one file from
the quantised IR (and, for the host, the loaded model); none of them keeps timestamps, so the same
input gives the same bytes."""
