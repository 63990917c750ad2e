"""FrameSequence: the sequence protocol that the dataset readers share.

A reader holds one array per frame of everything it knows before reading a
frame (ids, label rows, where the frame lies in its files) and reads the frame
itself when it is asked for. :class:`FrameSequence` gives such a reader
``len``, iteration, indexing by an int (a :class:`~rposelib.frames.Frame`) and
by a slice, an index list or array, or a boolean mask (a sub-dataset of the
same class that shares the files and still reads lazily). Used by
:class:`~rposelib.datasets.itop.ITOPDataset` and
:class:`~rposelib.datasets.utd.UTDDataset`.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np
import torch.utils.data

from rposelib.frames import Frame

__all__ = ["FrameSequence"]


class FrameSequence(torch.utils.data.Dataset):
    """A torch Dataset of frames, indexed and sliced like a sequence.

    A subclass names its per-frame arrays in ``_row_fields`` (the first one
    gives the length; a sub-dataset holds the selected rows of each) and the
    dataset in ``_label`` (for the IndexError message), and implements
    ``_frame(i)``, which reads frame ``i`` with ``0 <= i < len(self)``.
    State that must not be shared with a sub-dataset (a cache) is reset by
    overriding :meth:`_subset` and calling it first.
    """

    #: Names of the (N, ...) arrays with one row per frame; the first gives ``len``.
    _row_fields: ClassVar[tuple[str, ...]] = ()
    #: The dataset's name in error messages, e.g. ``"ITOP"``.
    _label: ClassVar[str] = "dataset"

    def _frame(self, i: int) -> Frame:
        raise NotImplementedError

    def __len__(self) -> int:
        return len(getattr(self, self._row_fields[0]))

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]

    def __getitem__(self, index: int | slice | np.ndarray | list) -> Any:
        """A Frame for an int; a lazy sub-dataset (same class) for a slice, index array or mask.

        Raises:
            IndexError: an int outside ``[-len, len)``.
        """
        if isinstance(index, slice):
            return self._subset(np.arange(len(self))[index])
        if isinstance(index, (list, np.ndarray)):
            idx = np.asarray(index)
            if idx.dtype == bool:
                idx = np.flatnonzero(idx)
            return self._subset(np.arange(len(self))[idx])
        i = int(index)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"{self._label} index {index} out of range for {len(self)} frames")
        return self._frame(i)

    def _subset(self, idx: np.ndarray) -> Any:
        """A shallow copy holding rows ``idx`` of every array in ``_row_fields``."""
        new = copy.copy(self)
        for name in self._row_fields:
            setattr(new, name, getattr(self, name)[idx])
        return new
