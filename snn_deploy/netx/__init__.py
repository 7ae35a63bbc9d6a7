"""The lava-dl netx HDF5 format: one reader, one writer, one layer geometry.

``read_netx`` gives a typed :class:`NetxNetwork` (what ``lava.lib.dl.netx.hdf5.Network``
builds), ``write_netx`` writes typed blocks, ``LayerGeometry`` is the geometry every stage uses.
This package imports neither Lava nor any other stage of snn-deploy.
"""

from snn_deploy.netx.geometry import LayerGeometry
from snn_deploy.netx.reader import (
    NetxLayer,
    NetxNetwork,
    NeuronParams,
    SigmaDeltaParams,
    group_path,
    infer_input_shape,
    layer_name,
    read_netx,
)
from snn_deploy.netx.writer import (
    ConvBlock,
    CubaNeuron,
    DenseBlock,
    InputBlock,
    SdnnNeuron,
    write_netx,
)

__all__ = [
    "ConvBlock",
    "CubaNeuron",
    "DenseBlock",
    "InputBlock",
    "LayerGeometry",
    "NetxLayer",
    "NetxNetwork",
    "NeuronParams",
    "SdnnNeuron",
    "SigmaDeltaParams",
    "group_path",
    "infer_input_shape",
    "layer_name",
    "read_netx",
    "write_netx",
]
