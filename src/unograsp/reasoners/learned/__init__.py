"""The learned reasoner (``--reasoner learned``): pair features, a boosted-tree model file, the reasoner.

Importing this package registers the reasoner; it needs only numpy, scipy and
OpenCV (scikit-learn is needed only to train a model, :mod:`unograsp.train.learned`).
"""

from unograsp.reasoners.learned.reasoner import LearnedReasoner, analyse

__all__ = ["LearnedReasoner", "analyse"]
