"""Compiler passes: each a pure function from one ``ir.Graph`` stage to the next.

``fuse_bn`` (imported -> fused), ``map_neurons`` (fused -> mapped), ``quantise`` (mapped ->
quantised), ``finetune`` (quantised -> quantised, QAT with the fixed-point forward in the loop).
"""
