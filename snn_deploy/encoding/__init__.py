"""Scanline streaming and SpikeClouds encoding (paper Sec. III-B, III-C, IV-D).

``config.EncodingConfig`` -> ``scanlines.assign_scanlines`` -> ``spikecloud.encode_points``
-> ``SpikeCloud`` (CSR event packets per scanline); ``metrics`` holds M_Sensor / M_Feat.
"""
