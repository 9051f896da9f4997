//! ToM2C's message sender: the graph network `PropNet` of `model.py:225-394` (`Graph_Infer`),
//! which reads one graph per reasoning agent and scores each edge "send" or "do not send".
//!
//! With `F` node features, `D` hidden units and `P` propagation steps, over every graph of `N`
//! nodes (`r` the receiving end of an edge, `s` the sending end; `model.py:300-357`):
//!
//! ```text
//! node_enc_r  = ReLU(W_ne node_r)                          (node_encoder, F -> D)
//! edge_enc_rs = ReLU(W_ee [node_r, node_s])                (edge_encoder, 2F -> D)
//! node_eff^0 = node_enc, edge_eff^0 = edge_enc; for t in 0..P:
//!   edge_eff^{t+1}_rs = EdgeProp_t([node_eff^t_r, node_eff^t_s, edge_eff^t_rs])   (3D -> D -> D)
//!   agg_r            = sum_s edge_eff^{t+1}_rs            (s = r included)
//!   node_eff^{t+1}_r = NodeProp([node_enc_r, node_eff^t_r, agg_r])              (3D -> D -> D)
//! logits_rs = EdgePred([edge_eff^P_rs, edge_enc_rs])                           (2D -> D -> 2)
//! ```
//!
//! every layer ReLU but the last of `EdgePred` (linear); `EdgeProp_t` a module per step,
//! `NodeProp` one module shared by the steps (as the code).
//!
//! ToM2C reads one row of each graph's logits, the edges `(i, s)` of the reasoning agent `i`
//! (`model.py:895-896`): [`PropNet::forward`] computes only what those depend on, the same
//! numbers with less arithmetic. The last step's `EdgeProp` runs on the focus row's edges only,
//! and the last `NodeProp` (whose output no logit reads) not at all.

use serde::{Deserialize, Serialize};

use crate::nn::{Activation, Mlp, MlpCache};

/// The sender's graph network; see the module docs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PropNet {
    /// `F -> D`, ReLU.
    pub node_enc: Mlp,
    /// `2F -> D`, ReLU.
    pub edge_enc: Mlp,
    /// One `3D -> D -> D` (ReLU, ReLU) per step.
    pub edge_prop: Vec<Mlp>,
    /// `3D -> D -> D` (ReLU, ReLU), shared by the steps.
    pub node_prop: Mlp,
    /// `2D -> D -> 2` (ReLU, linear).
    pub edge_pred: Mlp,
}

/// What [`PropNet::forward`] keeps for [`PropNet::backward`].
#[derive(Clone, Debug, Default)]
pub struct PropCache {
    graphs: usize,
    nodes: usize,
    node_enc: MlpCache,
    edge_enc: MlpCache,
    edge_prop: Vec<MlpCache>,
    node_prop: Vec<MlpCache>,
    edge_pred: MlpCache,
    /// The focus node of each graph.
    focus: Vec<usize>,
    /// `node_eff^t`, `t = 0..P` (the last step's is never needed), `graphs x N x D`.
    node_eff: Vec<Vec<f32>>,
    /// `edge_eff^t`, `t = 0..P`, `graphs x N x N x D`; `edge_eff^P` of the focus edges only,
    /// `graphs x N x D`.
    edge_eff: Vec<Vec<f32>>,
    buf: Vec<f32>,
    /// The backward pass's buffers, kept so that a repeated pass allocates nothing.
    back: Back,
}

#[derive(Clone, Debug, Default)]
struct Back {
    d_in: Vec<f32>,
    d_edge_enc: Vec<f32>,
    d_last: Vec<f32>,
    d_ep: Vec<f32>,
    d_node: Vec<f32>,
    d_edge: Vec<f32>,
    d_node_enc: Vec<f32>,
    d_np: Vec<f32>,
    d_prev_node: Vec<f32>,
    d_prev_edge: Vec<f32>,
}

/// `buf` as `len` zeros, reusing its allocation.
fn zeroed(buf: &mut Vec<f32>, len: usize) -> &mut Vec<f32> {
    buf.clear();
    buf.resize(len, 0.0);
    buf
}

impl PropCache {
    /// Logits of the focus edges `(focus_g, s)` of the last forward, `graphs x N (s) x 2`.
    pub fn logits(&self) -> &[f32] {
        self.edge_pred.output()
    }
}

impl PropNet {
    /// A network over `features`-wide nodes with `hidden` units and `steps` propagation steps.
    pub fn new(features: usize, hidden: usize, steps: usize, seed: u64) -> Self {
        let (f, d) = (features, hidden);
        let relu = |sizes: &[usize], out: Activation, salt: u64| {
            Mlp::new(sizes, Activation::Relu, out, seed ^ salt)
        };
        Self {
            node_enc: relu(&[f, d], Activation::Relu, 0x90DE),
            edge_enc: relu(&[2 * f, d], Activation::Relu, 0xED9E),
            edge_prop: (0..steps)
                .map(|t| relu(&[3 * d, d, d], Activation::Relu, 0xE9E0 + t as u64))
                .collect(),
            node_prop: relu(&[3 * d, d, d], Activation::Relu, 0x90E0),
            edge_pred: relu(&[2 * d, d, 2], Activation::Identity, 0x94ED),
        }
    }

    /// A network of the same shapes with every parameter zero (a gradient accumulator).
    pub fn zeros_like(&self) -> Self {
        let mut z = self.clone();
        for p in z.params_mut() {
            p.fill(0.0);
        }
        z
    }

    /// Every parameter vector, in a fixed order.
    pub fn params_mut(&mut self) -> Vec<&mut Vec<f32>> {
        let mut v = vec![&mut self.node_enc.params, &mut self.edge_enc.params];
        v.extend(self.edge_prop.iter_mut().map(|m| &mut m.params));
        v.push(&mut self.node_prop.params);
        v.push(&mut self.edge_pred.params);
        v
    }

    /// Node features `F`.
    pub fn features(&self) -> usize {
        self.node_enc.input_dim()
    }

    /// Hidden units `D`.
    pub fn hidden(&self) -> usize {
        self.node_enc.output_dim()
    }

    /// The shapes agree with each other.
    pub fn validate(&self) -> Result<(), String> {
        let (f, d) = (self.features(), self.hidden());
        let ok = self.edge_enc.sizes == [2 * f, d]
            && !self.edge_prop.is_empty()
            && self.edge_prop.iter().all(|m| m.sizes == [3 * d, d, d])
            && self.node_prop.sizes == [3 * d, d, d]
            && self.edge_pred.sizes == [2 * d, d, 2];
        let valid = [
            &self.node_enc,
            &self.edge_enc,
            &self.node_prop,
            &self.edge_pred,
        ]
        .into_iter()
        .chain(&self.edge_prop)
        .try_for_each(|m| m.validate());
        valid?;
        if ok {
            Ok(())
        } else {
            Err("the sender's graph network has inconsistent layer sizes".into())
        }
    }

    /// Forward `nodes` (`graphs x n x F`); the logits of the edges `(focus[g], s)` of each
    /// graph `g` are [`PropCache::logits`].
    pub fn forward(
        &self,
        nodes: &[f32],
        graphs: usize,
        n: usize,
        focus: &[usize],
        c: &mut PropCache,
    ) {
        let (f, d, p) = (self.features(), self.hidden(), self.edge_prop.len());
        assert_eq!(nodes.len(), graphs * n * f, "PropNet node features");
        assert_eq!(focus.len(), graphs, "one focus node per graph");
        c.graphs = graphs;
        c.nodes = n;
        c.focus.clear();
        c.focus.extend_from_slice(focus);
        c.edge_prop.resize_with(p, Default::default);
        c.node_prop.resize_with(p, Default::default);
        c.node_eff.resize_with(p, Vec::new);
        c.edge_eff.resize_with(p + 1, Vec::new);
        let (gn, gnn) = (graphs * n, graphs * n * n);
        let out = self.node_enc.forward(nodes, gn, &mut c.node_enc);
        c.node_eff[0].clear();
        c.node_eff[0].extend_from_slice(out);
        // [node_r, node_s] per edge.
        c.buf.clear();
        for g in 0..graphs {
            for r in 0..n {
                for s in 0..n {
                    let at = |j: usize| (g * n + j) * f;
                    c.buf.extend_from_slice(&nodes[at(r)..at(r) + f]);
                    c.buf.extend_from_slice(&nodes[at(s)..at(s) + f]);
                }
            }
        }
        let out = self.edge_enc.forward(&c.buf, gnn, &mut c.edge_enc);
        c.edge_eff[0].clear();
        c.edge_eff[0].extend_from_slice(out);
        for t in 0..p {
            let last = t + 1 == p;
            c.buf.clear();
            for g in 0..graphs {
                let rs: Vec<usize> = if last {
                    vec![focus[g]]
                } else {
                    (0..n).collect()
                };
                for r in rs {
                    for s in 0..n {
                        let ne = &c.node_eff[t];
                        let e = ((g * n + r) * n + s) * d;
                        c.buf
                            .extend_from_slice(&ne[(g * n + r) * d..(g * n + r + 1) * d]);
                        c.buf
                            .extend_from_slice(&ne[(g * n + s) * d..(g * n + s + 1) * d]);
                        c.buf.extend_from_slice(&c.edge_eff[t][e..e + d]);
                    }
                }
            }
            let rows = if last { gn } else { gnn };
            let out = self.edge_prop[t].forward(&c.buf, rows, &mut c.edge_prop[t]);
            c.edge_eff[t + 1].clear();
            c.edge_eff[t + 1].extend_from_slice(out);
            if last {
                break;
            }
            let next = &c.edge_eff[t + 1];
            c.buf.clear();
            for g in 0..graphs {
                for r in 0..n {
                    let at = (g * n + r) * d;
                    c.buf.extend_from_slice(&c.node_eff[0][at..at + d]);
                    c.buf.extend_from_slice(&c.node_eff[t][at..at + d]);
                    let start = c.buf.len();
                    c.buf.resize(start + d, 0.0);
                    for s in 0..n {
                        let e = ((g * n + r) * n + s) * d;
                        for (a, v) in c.buf[start..].iter_mut().zip(&next[e..e + d]) {
                            *a += v;
                        }
                    }
                }
            }
            let out = self.node_prop.forward(&c.buf, gn, &mut c.node_prop[t]);
            c.node_eff[t + 1].clear();
            c.node_eff[t + 1].extend_from_slice(out);
        }
        c.buf.clear();
        for (g, &fg) in focus.iter().enumerate() {
            for s in 0..n {
                let e = (g * n + fg) * n + s;
                let fe = g * n + s;
                c.buf
                    .extend_from_slice(&c.edge_eff[p][fe * d..(fe + 1) * d]);
                c.buf.extend_from_slice(&c.edge_eff[0][e * d..(e + 1) * d]);
            }
        }
        self.edge_pred.forward(&c.buf, gn, &mut c.edge_pred);
    }

    /// Backpropagate `d_logits` (`graphs x N x 2`, the focus edges) through the last forward
    /// in `c`, adding the parameter gradients into `grads` (a [`PropNet::zeros_like`]). The
    /// node features are inputs the sender does not train (ToM2C detaches them,
    /// `model.py:889-891`): no gradient is returned for them.
    pub fn backward(&self, c: &mut PropCache, d_logits: &[f32], grads: &mut PropNet) {
        let (d, p) = (self.hidden(), self.edge_prop.len());
        let (graphs, n) = (c.graphs, c.nodes);
        let (gn, gnn) = (graphs * n, graphs * n * n);

        let edge = |g: usize, r: usize, s: usize| (g * n + r) * n + s;
        let mut b = std::mem::take(&mut c.back);
        let Back {
            d_in,
            d_edge_enc,
            d_last,
            d_ep,
            d_node,
            d_edge,
            d_node_enc,
            d_np,
            d_prev_node,
            d_prev_edge,
        } = &mut b;
        self.back_last(
            c, d_logits, grads, d_in, d_edge_enc, d_last, d_ep, d_node, d_edge,
        );
        zeroed(d_node_enc, gn * d);
        zeroed(d_np, gn * 3 * d);
        zeroed(d_ep, gnn * 3 * d);
        for t in (0..p - 1).rev() {
            // node_eff^{t+1} = NodeProp([node_enc, node_eff^t, agg]); d_node is its gradient.
            self.node_prop.backward(
                &mut c.node_prop[t],
                d_node,
                Some(&mut grads.node_prop.params),
                Some(d_np),
            );
            zeroed(d_prev_node, gn * d);
            for r in 0..gn {
                let row = &d_np[r * 3 * d..(r + 1) * 3 * d];
                for k in 0..d {
                    d_node_enc[r * d + k] += row[k];
                    d_prev_node[r * d + k] += row[d + k];
                }
                // agg_r = sum_s edge_eff^{t+1}_rs.
                for s in 0..n {
                    let e = (r * n + s) * d;
                    for k in 0..d {
                        d_edge[e + k] += row[2 * d + k];
                    }
                }
            }
            // edge_eff^{t+1} = EdgeProp_t([node_eff^t_r, node_eff^t_s, edge_eff^t]).
            self.edge_prop[t].backward(
                &mut c.edge_prop[t],
                d_edge,
                Some(&mut grads.edge_prop[t].params),
                Some(d_ep),
            );
            zeroed(d_prev_edge, gnn * d);
            for g in 0..graphs {
                for r in 0..n {
                    for s in 0..n {
                        let e = edge(g, r, s);
                        let row = &d_ep[e * 3 * d..(e + 1) * 3 * d];
                        for k in 0..d {
                            d_prev_node[(g * n + r) * d + k] += row[k];
                            d_prev_node[(g * n + s) * d + k] += row[d + k];
                            d_prev_edge[e * d + k] = row[2 * d + k];
                        }
                    }
                }
            }
            std::mem::swap(d_node, d_prev_node);
            std::mem::swap(d_edge, d_prev_edge);
        }
        // node_eff^0 = node_enc, edge_eff^0 = edge_enc.
        for (a, v) in d_node_enc.iter_mut().zip(d_node.iter()) {
            *a += v;
        }
        for (a, v) in d_edge_enc.iter_mut().zip(d_edge.iter()) {
            *a += v;
        }
        self.node_enc.backward(
            &mut c.node_enc,
            d_node_enc,
            Some(&mut grads.node_enc.params),
            None,
        );
        self.edge_enc.backward(
            &mut c.edge_enc,
            d_edge_enc,
            Some(&mut grads.edge_enc.params),
            None,
        );
        c.back = b;
    }

    /// The backward pass of `EdgePred` and of the last step's `EdgeProp` (the focus edges):
    /// leaves `dL/d node_eff^{P-1}` in `d_node`, `dL/d edge_eff^{P-1}` in `d_edge` and the
    /// `EdgePred` part of `dL/d edge_enc` in `d_edge_enc`.
    #[allow(clippy::too_many_arguments)]
    fn back_last(
        &self,
        c: &mut PropCache,
        d_logits: &[f32],
        grads: &mut PropNet,
        d_in: &mut Vec<f32>,
        d_edge_enc: &mut Vec<f32>,
        d_last: &mut Vec<f32>,
        d_ep: &mut Vec<f32>,
        d_node: &mut Vec<f32>,
        d_edge: &mut Vec<f32>,
    ) {
        let (d, p) = (self.hidden(), self.edge_prop.len());
        let (graphs, n) = (c.graphs, c.nodes);
        let (gn, gnn) = (graphs * n, graphs * n * n);
        let focus = c.focus.clone();
        let edge = |g: usize, r: usize, s: usize| (g * n + r) * n + s;
        zeroed(d_in, gn * 2 * d);
        self.edge_pred.backward(
            &mut c.edge_pred,
            d_logits,
            Some(&mut grads.edge_pred.params),
            Some(d_in),
        );
        // dL/d edge_enc (also edge_eff^0), and dL/d edge_eff^P of the focus edges.
        zeroed(d_edge_enc, gnn * d);
        zeroed(d_last, gn * d);
        for g in 0..graphs {
            for s in 0..n {
                let row = &d_in[(g * n + s) * 2 * d..(g * n + s + 1) * 2 * d];
                d_last[(g * n + s) * d..(g * n + s + 1) * d].copy_from_slice(&row[..d]);
                let e = edge(g, focus[g], s);
                d_edge_enc[e * d..(e + 1) * d].copy_from_slice(&row[d..]);
            }
        }
        // The last step: EdgeProp_{P-1} on the focus edges.
        zeroed(d_ep, gn * 3 * d);
        self.edge_prop[p - 1].backward(
            &mut c.edge_prop[p - 1],
            d_last,
            Some(&mut grads.edge_prop[p - 1].params),
            Some(d_ep),
        );
        zeroed(d_node, gn * d); // dL/d node_eff^t
        zeroed(d_edge, gnn * d); // dL/d edge_eff^t
        for g in 0..graphs {
            let r = focus[g];
            for s in 0..n {
                let row = &d_ep[(g * n + s) * 3 * d..(g * n + s + 1) * 3 * d];
                let e = edge(g, r, s);
                for k in 0..d {
                    d_node[(g * n + r) * d + k] += row[k];
                    d_node[(g * n + s) * d + k] += row[d + k];
                    d_edge[e * d + k] = row[2 * d + k];
                }
            }
        }
    }
}
