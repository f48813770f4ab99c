"""Hardware parameters: provenance on every number, defaults valid, faults off and checked."""

import pytest

from mm_drake.params import (
    DacFault,
    DacParams,
    EncoderDropout,
    EncoderGlitch,
    EncoderParams,
    GaugeFault,
    HardwareParams,
    StrainGaugeParams,
    provenance,
    validate,
)


def test_defaults_valid_with_provenance_and_no_faults():
    params = HardwareParams()
    validate(params)
    rows = provenance(params)
    assert len(rows) >= 25
    assert all(source.startswith(("paper §", "assumption:", "derived:")) for *_, source in rows)
    assert not params.encoder.glitches and not params.encoder.dropouts
    assert not params.gauges.faults and not params.dac.faults


@pytest.mark.parametrize(
    "params, pattern",
    [
        (EncoderParams(glitches=[EncoderGlitch(channel=8)]), r"glitches\[0\]\.channel"),
        (EncoderParams(glitches=[EncoderGlitch(time=0.0)]), r"glitches\[0\]\.time"),
        (EncoderParams(dropouts=[EncoderDropout(start=0.5, end=0.4)]), r"dropouts\[0\]\.end"),
        (StrainGaugeParams(faults=[GaugeFault(kind="melted")]), r"faults\[0\]\.kind"),
        (StrainGaugeParams(faults=[GaugeFault(channel=5)]), r"faults\[0\]\.channel"),
        (DacParams(faults=[DacFault(channel=-1)]), r"faults\[0\]\.channel"),
        (EncoderParams(already_homed=1), "already_homed"),
    ],
)
def test_bad_fault_descriptions(params, pattern):
    with pytest.raises(ValueError, match=pattern):
        validate(params)
