/**
 * @file vectors.h
 * @brief Test vectors shared by the firmware image and the host check.
 *
 * The data (vectors_data.c) is generated on the host by make_vectors.py from the project's
 * simulated rig: one input signal (float32, the firmware's sample type) and the tracker
 * settings of every case run over it. The settings are written as
 * literals of the kernel's real type, so the double build sees exactly the values the Python
 * side passes to the kernel and the float build sees their float rounding.
 */
#ifndef FW_VECTORS_H
#define FW_VECTORS_H

#include "mgw_config.h"

/** Settings of one tracker run: the fields of mgw_mode_config besides fs. */
typedef struct {
    const char *name;            /**< case name, also used by compare.py */
    mgw_real f0;                 /**< initial centre frequency, Hz */
    mgw_real cycles;             /**< wavelet cycles */
    mgw_real memory_s;           /**< estimator memory, s */
    mgw_real tolerance;          /**< retune tolerance (fraction of fw) */
    mgw_real min_retune_s;       /**< minimum time between retunes, s */
    mgw_real samples_per_period; /**< decimated samples per period at f0 */
    int estimator;               /**< MGW_EST_RIV or MGW_EST_LS */
    int adapt;                   /**< nonzero: retune as the mode drifts */
} fw_case;

extern const mgw_real fw_vec_fs;    /**< sampling rate of the input, Hz */
extern const uint32_t fw_vec_len;   /**< number of input samples */
extern const float fw_vec_x[];      /**< the input samples */
extern const fw_case fw_cases[];    /**< the tracker runs */
extern const uint32_t fw_case_count; /**< number of entries in fw_cases */

#endif /* FW_VECTORS_H */
