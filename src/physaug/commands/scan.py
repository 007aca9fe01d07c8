"""``physaug scan DIR``: a folder of mocap files as a table of clips."""
from __future__ import annotations

import argparse

NAME = "scan"
HELP = "list the motion files of a folder as a table (path, skeleton, class, actor, frames, fps)"
ORDER = 15


def add_arguments(p: argparse.ArgumentParser) -> None:
    from physaug.commands import add_classes, add_heldout

    p.add_argument("folder", metavar="DIR", help="folder of HDM05 cut files or CMU files (searched recursively)")
    add_classes(p, "class labels to keep, comma-separated")
    p.add_argument("--cmu-index", help="CMU trial index CSV to label CMU files (cmu_motion_index.csv)")
    p.add_argument("--labels", metavar="FILE", help="label manifest (CSV or TOML: path,label,actor; default: "
                                                  "labels.csv or labels.toml in DIR)")
    p.add_argument("--folder-labels", action="store_true", help="label the other files by their parent folder")
    add_heldout(p, "actor to hold out: print the train/test sizes of that split")
    p.add_argument("--out", help="write the table as TSV here (default: print it)")


def run(args: argparse.Namespace) -> int:
    from collections import Counter

    from physaug.io.datasets import leave_one_actor_out, scan, write_table

    classes = args.classes or None
    clips = scan(args.folder, classes=classes, cmu_index=args.cmu_index, labels=args.labels,
                 folder_labels=args.folder_labels)
    if args.out:
        write_table(clips, args.out)
        print(f"wrote {len(clips)} clips to {args.out}")
    else:
        for c in clips:
            print(f"{c.path}\t{c.label or '-'}\t{c.actor or '-'}\t{c.frames}\t{c.fps:g}\t{c.label_source or '-'}")
    by = Counter((c.label or "-", c.actor or "-") for c in clips)
    labels = sorted({k[0] for k in by})
    actors = sorted({k[1] for k in by})
    print(f"{len(clips)} clips, {len(labels)} classes, {len(actors)} actors")
    print("class".ljust(28) + "".join(a.rjust(5) for a in actors))
    for lab in labels:
        print(lab[:27].ljust(28) + "".join(str(by.get((lab, a), 0)).rjust(5) for a in actors))
    if args.heldout:
        train, test = leave_one_actor_out(clips, args.heldout)
        print(f"leave-one-actor-out ({args.heldout}): train {len(train)}, test {len(test)}")
    return 0
