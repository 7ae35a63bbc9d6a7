"""The classical CPU people detector (Random Forest on point-cloud segments): the toolkit's
non-neuromorphic baseline.

Pipeline per frame: ``ground`` (region-growing ground removal) -> ``segmentation`` (DBSCAN) ->
``features`` (75-d vector of 15 descriptors per segment) -> a classifier (``classifiers``: Random
Forest, MLP; ``pointnet``: a small PointNet on the raw segment points). ``labels`` gives each
segment its ground-truth class from the boxes, ``metrics`` matches person segments to ground-truth
people, ``people_rfc`` runs the experiment of the paper's Table 2 and ``annotations`` reads and
writes the paper's per-object annotation format (Table 1).
"""
