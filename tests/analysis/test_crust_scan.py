"""The crust scan: the Kursk anomaly's box stronger than a held-out world region's, boxes near the world sets marked."""

from __future__ import annotations

from analysis.crust_scan import crust_rms, near_world, scan


def test_the_kursk_anomaly_outweighs_a_held_out_region() -> None:
    """Kursk's box ~410 nT RMS against Iberia's (a held-out region) ~30, on a coarse 1° grid."""
    assert crust_rms(45.0, 30.0, spacing=1.0) > 2 * crust_rms(36.0, -10.0, spacing=1.0)


def test_boxes_are_marked_by_the_world_set_they_touch() -> None:
    assert near_world(36.0, -10.0) == "held_out"  # Iberia itself
    assert near_world(45.0, 30.0) == "held_out"  # Kursk's anomaly, held out
    assert near_world(0.0, 15.0) == "train_crust"  # Bangui's, where a crustal world trains
    assert near_world(55.0, 120.0) == ""  # the Aldan shield: in no set


def test_the_scan_ranks_the_strongest_first() -> None:
    boxes = scan(step=10.0, lats=(40.0, 50.0), spacing=2.0)
    assert [b.rms_nT for b in boxes] == sorted((b.rms_nT for b in boxes), reverse=True)
    assert (boxes[0].lat, boxes[0].lon) in {(40.0, 30.0), (50.0, 30.0)}  # the Kursk anomaly's boxes lead
