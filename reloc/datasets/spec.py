"""Which dataset split a stage reads: :class:`DatasetSpec`, opened with :func:`open_dataset`.

    spec = DatasetSpec("7scenes", root="/data/7scenes", scene="chess", split="train")
    ds = open_dataset(spec, image_size=128)     # PoseDataset, images fitted to 128 x 128 in memory
    test = open_dataset(spec.with_split("test"))

The command-line form is ``--dataset KIND --root R --scene S [--split train|test]
[--dataset-option KEY=VALUE ...]`` (:func:`add_dataset_arguments`, :func:`spec_from_args`).
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reloc.config import parse_key_values
from reloc.datasets.paths import check_folder_name
from reloc.datasets.pose_dataset import PoseDataset
from reloc.datasets.registry import canonical_kind, check_options, dataset_kinds, load_pose_dataset

__all__ = ["DatasetSpec", "open_dataset", "add_dataset_arguments", "spec_from_args"]


@dataclass(frozen=True)
class DatasetSpec:
    """One split of one scene of a registered dataset kind.

    kind: a registered kind or alias (``reloc.datasets.DATASETS``; stored as the registered kind);
    root: the dataset folder; scene: a folder name under ``root`` (None: ``root`` is the scene, for
    ``synthetic`` and ``posefile``); split: ``train``, ``test``, ... (``all`` for a whole synthetic
    folder); options: the loader's keyword options (e.g. ``{"quaternion": "world_from_cam"}``).
    Validated on construction without touching the disk; :meth:`check` tests that the folders exist.
    """

    kind: str
    root: str
    scene: str | None = None
    split: str = "test"
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", canonical_kind(self.kind))
        if not isinstance(self.root, (str, Path)) or not str(self.root):
            raise ValueError(f"dataset root must be a folder path, got {self.root!r}")
        object.__setattr__(self, "root", str(self.root))
        if self.scene is not None:
            check_folder_name(self.scene, "--scene")
        check_folder_name(self.split, "--split")
        if not isinstance(self.options, Mapping):
            raise ValueError(f"dataset options must be a mapping, got {type(self.options).__name__}")
        object.__setattr__(self, "options", dict(self.options))
        check_options(self.kind, self.options)

    @property
    def label(self) -> str:
        """``kind:scene/split`` for messages and checkpoint metadata."""
        return f"{self.kind}:{self.scene + '/' if self.scene else ''}{self.split}"

    @property
    def name(self) -> str:
        """The scene's report name: the scene, else the root folder's name."""
        return self.scene or Path(self.root).resolve().name

    def with_split(self, split: str) -> DatasetSpec:
        return dataclasses.replace(self, split=split)

    def check(self) -> DatasetSpec:
        """``FileNotFoundError`` naming the folder if the root (or ``root/scene``) does not exist. -> self."""
        root = Path(self.root)
        if not root.is_dir():
            raise FileNotFoundError(f"--root {root}: no such dataset folder")
        if self.scene is not None and not (root / self.scene).is_dir():
            raise FileNotFoundError(f"--scene {self.scene}: no folder {root / self.scene}")
        return self

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def open_dataset(spec: DatasetSpec, *, image_size: int | None = None, progress: bool = False) -> PoseDataset:
    """Load ``spec``; with ``image_size``, read every image once and fit it to ``image_size`` x
    ``image_size`` (:meth:`PoseDataset.resized`, with a progress bar if ``progress``)."""
    ds = load_pose_dataset(spec.kind, spec.root, spec.scene, spec.split, **spec.options)
    return ds if image_size is None else ds.resized(image_size, progress=progress)


def add_dataset_arguments(parser: argparse.ArgumentParser) -> None:
    """``--dataset KIND --root R --scene S --dataset-option KEY=VALUE`` (the caller adds ``--split``)."""
    group = parser.add_argument_group("real or custom datasets (instead of --data)")
    group.add_argument("--dataset", choices=dataset_kinds(), metavar="KIND", help=f"{', '.join(dataset_kinds())}")
    group.add_argument("--root", metavar="R", help="dataset root folder (holds the scene folders)")
    group.add_argument("--scene", metavar="S", help="scene folder under --root (e.g. chess, KingsCollege)")
    group.add_argument(
        "--dataset-option",
        nargs="*",
        metavar="KEY=VALUE",
        help="loader options, e.g. quaternion=world_from_cam (cambridge), layout=vapor (7scenes)",
    )


def spec_from_args(args: argparse.Namespace, split: str) -> DatasetSpec | None:
    """The :class:`DatasetSpec` of ``--dataset/--root/--scene/--dataset-option`` for ``split``, or None
    without ``--dataset``. ``ValueError`` when dataset arguments come without ``--dataset``, when
    ``--dataset`` comes without ``--root``, or together with ``--data``."""
    given = [
        k for k, v in (("--root", args.root), ("--scene", args.scene), ("--dataset-option", args.dataset_option)) if v
    ]
    if args.dataset is None:
        if given:
            raise ValueError(f"{', '.join(given)} need --dataset KIND (one of {', '.join(dataset_kinds())})")
        return None
    if getattr(args, "data", None):
        raise ValueError("give either --data DIR (a synth_scenes folder) or --dataset KIND --root R, not both")
    if not args.root:
        raise ValueError(f"--dataset {args.dataset} needs --root R (the dataset folder)")
    options = parse_key_values(args.dataset_option, "--dataset-option")
    return DatasetSpec(args.dataset, args.root, args.scene, split, options)
