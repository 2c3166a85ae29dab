/**
 * @file refmath.c
 * @brief Diagnostic only: the float functions of libm that the kernel calls, made identical on
 *        the target and the host.
 *
 * newlib (Cortex-M4F) and glibc (x86-64) implement expf, cosf, sinf, logf and atan2f differently;
 * both are within one ulp, but they round a few percent of the arguments differently. Those
 * one-ulp differences in the filter taps and the forgetting factor are amplified by the
 * recursive estimator, so the firmware and the host float build agree only to float precision.
 *
 * Linked into both a firmware image and a host build, these definitions take the place of the
 * library's (static linking on the target, symbol interposition on the host): each result is
 * the double-precision function rounded once to float, which is the correctly rounded value
 * except in the vanishingly rare case of a double rounding, on both machines. With them the
 * two outputs are byte-identical, which shows that the kernel itself (compiler, FPU, ABI,
 * data layout) reproduces the host results exactly and that libm is the only difference.
 *
 * Compile with -fno-builtin (or -ffreestanding) so that the compiler does not turn
 * (float)exp((double)x) back into a call of expf. sqrtf, fabsf, floorf and ceilf are exact
 * in every library and are not replaced. sincosf is: where the kernel takes the sin and cos
 * of one angle (mgw_mode.c, centre), GCC on the host merges the two calls into glibc's
 * sincosf, which would otherwise bypass sinf and cosf here (a 2-ulp difference in
 * hz_per_cos at a retune, 31 s into the channel vectors' retune sequence). Never link this into a production image: the double
 * functions are software-emulated on an M4F.
 */
#include <math.h>

float expf(float x)
{
    return (float)exp((double)x);
}

float cosf(float x)
{
    return (float)cos((double)x);
}

float sinf(float x)
{
    return (float)sin((double)x);
}

float logf(float x)
{
    return (float)log((double)x);
}

float atan2f(float y, float x)
{
    return (float)atan2((double)y, (double)x);
}

void sincosf(float x, float *s, float *c); /* a GNU extension: not declared in C99's math.h */

void sincosf(float x, float *s, float *c)
{
    *s = (float)sin((double)x);
    *c = (float)cos((double)x);
}
