/**
 * @file mgw_link.c
 * @brief mgw_link_filtered(): FilteredSample frame -> estimator -> ModalResult frames.
 */
#include "mgw_link.h"

#include <math.h>

#define INDEX_MASK 0xFFFFu /* FilteredSample.SampleIndex is 16 bits */
#define HALF_RANGE 0x8000  /* unwrapping picks the value within +-2^15 of the previous */

static int finite_estimate(const mgw_estimate *e)
{
    return isfinite(e->freq_hz) && isfinite(e->damping) && isfinite(e->freq_sigma_hz) &&
           isfinite(e->damping_sigma) && isfinite(e->wavelet_freq_hz);
}

int mgw_link_filtered(mgw_mode *m, mgw_e2e_checker *chk, const uint8_t *data, size_t len,
                      mgw_link_io *io)
{
    mgw_filtered_sample fs;
    mgw_modal_result r;
    uint8_t counter = 0u;
    int64_t next, ahead;
    int rc, publish;
    if (m == NULL || chk == NULL || data == NULL || io == NULL) {
        return MGW_LINK_ERR_NULL;
    }
    io->action = MGW_ACT_NONE;
    if (len != MGW_CLASSIC_LEN || (m->pending && !io->allow_pending) || !chk->synced ||
        chk->profile != MGW_E2E_P11) {
        return MGW_LINK_DEFER;
    }
    if (mgw_unpack_filtered_sample(data, (uint8_t)len, io->mode, &fs, &counter) != MGW_FRAME_OK ||
        fs.pending) {
        return MGW_LINK_DEFER;
    }
    if (counter != (uint8_t)((chk->last_counter + 1u) % MGW_P11_COUNTER_MODULUS)) {
        return MGW_LINK_DEFER;
    }
    /* in uint64_t, so that no io value can overflow a signed type */
    next = (int64_t)((uint64_t)io->last_index + (uint64_t)m->decim);
    ahead = (int64_t)((uint64_t)next - (uint64_t)io->unwrap_prev);
    if ((uint32_t)fs.sample_index != ((uint32_t)next & INDEX_MASK) || ahead >= HALF_RANGE ||
        ahead < -HALF_RANGE || next > io->defer_after) {
        return MGW_LINK_DEFER;
    }
    /* Taken: from here on the frame is consumed as the general path would consume it. */
    (void)mgw_e2e_check_counter(chk, counter, io->now, NULL);
    io->index = io->last_index = io->unwrap_prev = next;
    io->previous = io->value;
    io->value = (mgw_real)fs.value;
    io->published = 0u;
    io->action = mgw_mode_update(m, io->value, (mgw_real)0, 0, &io->est);
    if (io->action != MGW_ACT_NONE || !finite_estimate(&io->est)) {
        return MGW_LINK_FED;
    }
    publish = io->publish_every != 0u && io->estimates % io->publish_every == 0u;
    io->estimates++;
    if (!publish) {
        return MGW_LINK_DONE;
    }
    r.freq_hz = io->est.freq_hz;
    r.freq_sigma = io->est.freq_sigma_hz;
    r.damping = io->est.damping;
    r.damping_sigma = io->est.damping_sigma;
    r.mode = io->mode;
    r.index_tag = (uint8_t)((uint64_t)next & 0xFFu);
    r.status = (uint8_t)(((io->est.status & io->invalid_mask) != 0u ? 0u : MGW_RESULT_VALID) |
                         ((io->est.status & io->retuning_mask) != 0u ? MGW_RESULT_RETUNING : 0u));
    rc = mgw_pack_modal_result(&r, io->counter_a, io->counter_b, io->frame_a, io->frame_b);
    if (rc < 0) { /* not reached: the estimate is finite and the mode valid */
        io->estimates--;
        return MGW_LINK_FED;
    }
    io->counter_a = (uint8_t)((io->counter_a + 1u) % MGW_P11_COUNTER_MODULUS);
    io->counter_b = (uint8_t)((io->counter_b + 1u) % MGW_P11_COUNTER_MODULUS);
    io->published = 1u;
    return MGW_LINK_DONE;
}
