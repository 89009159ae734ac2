// The tiled GEMM core of matmul.wgsl and conv.wgsl (prepended to both): a workgroup of 256
// threads computes a 64 x 64 output tile, thread (tx, ty) = (lid % 16, lid / 16) the 4 x 4
// register block of rows ty + 16 i and columns tx + 16 j, over K in steps of TK that the kernel
// stages into `lhs_tile` ([TK][TM]) and `rhs_tile` ([TK][TN]) with its own loads.

const TM: u32 = 64u;
const TN: u32 = 64u;
const TK: u32 = 16u;

var<workgroup> lhs_tile: array<f32, 1024>; // [TK][TM]
var<workgroup> rhs_tile: array<f32, 1024>; // [TK][TN]

// acc[i][j] += the staged K-step's lhs row (ty + 16 i) . rhs column (tx + 16 j), in K order.
fn accumulate_tile(acc: ptr<function, array<array<f32, 4>, 4>>, tx: u32, ty: u32) {
    for (var kk = 0u; kk < TK; kk++) {
        var ar: array<f32, 4>;
        var br: array<f32, 4>;
        for (var i = 0u; i < 4u; i++) {
            ar[i] = lhs_tile[kk * TM + ty + 16u * i];
            br[i] = rhs_tile[kk * TN + tx + 16u * i];
        }
        for (var i = 0u; i < 4u; i++) {
            for (var j = 0u; j < 4u; j++) {
                (*acc)[i][j] = fma(ar[i], br[j], (*acc)[i][j]);
            }
        }
    }
}
