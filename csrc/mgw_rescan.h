/**
 * @file mgw_rescan.h
 * @brief Re-acquisition scan: where a mode that left its filter's band went, from raw input.
 *
 * When the short guide has left the band (mgw_mode's re-acquisition), its frequency, fitted
 * through a filter centred elsewhere, is pulled towards that centre. A caller that holds the
 * raw input (mgw_tracker's ring) finds the mode instead as the centre at which a filter's
 * output power peaks: for one spectral line the power of a constant-Q filter's output is
 * largest when the filter is centred on it. The peak is interpolated (a parabola in log power
 * over log frequency), then refined by a least-squares AR(2) fit of the outputs of a filter
 * centred there (mgw_config.h, MGW_RESCAN_*). Where the filter at the old centre sees more
 * power than the peak, the mode has not left (the short guide was off by chance): the scan
 * says so, and the re-acquisition is cancelled.
 * No state; the taps are built in the caller's scratch filter.
 */
#ifndef MGW_RESCAN_H
#define MGW_RESCAN_H

#include "mgw_wavelet.h"

/**
 * @brief Decimated instants a scan can use from the ring: at most @p wanted, and only as many
 *        as the longest filter of the scan range still finds in it.
 * @param fs sampling rate, Hz
 * @param cycles the filters' Morlet cycles
 * @param decim decimation D (inputs per instant)
 * @param lo lowest centre whose filter the scan runs (its range's or the old centre), Hz
 * @param wanted instants wanted
 * @return instants (0 when not even three fit)
 */
uint32_t mgw_rescan_instants(mgw_real fs, mgw_real cycles, uint32_t decim, mgw_real lo,
                             uint32_t wanted);

/**
 * @brief Scan for a mode that left the filter's band.
 * @param r raw input history (the newest sample is the current instant's)
 * @param scratch a filter the scan may overwrite
 * @param fs sampling rate, Hz
 * @param cycles the filters' Morlet cycles
 * @param decim decimation D
 * @param wanted decimated instants wanted (fewer where the ring is too short for the longest
 *        filter the scan runs: mgw_rescan_instants())
 * @param td decimated sample interval D / fs, s
 * @param fw the filter's present centre, Hz
 * @param target the guide's frequency, Hz (the scan looks from there away from @p fw)
 * @param fmin lowest centre allowed, Hz
 * @param fmax highest centre allowed, Hz
 * @return the mode's frequency; @p target when the power is largest at an end of the range
 *         (the mode is beyond it, or just short of it); @p fw when the filter at @p fw sees
 *         more power than the peak (the mode has not left: the caller cancels the
 *         re-acquisition)
 */
mgw_real mgw_rescan(const mgw_ring *r, mgw_wavelet *scratch, mgw_real fs, mgw_real cycles,
                    uint32_t decim, uint32_t wanted, mgw_real td, mgw_real fw, mgw_real target,
                    mgw_real fmin, mgw_real fmax);

#endif /* MGW_RESCAN_H */
