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
    /// `node_eff^t`, `t = 0..=P`, `graphs x N x D`.
    node_eff: Vec<Vec<f32>>,
    /// `edge_eff^t`, `t = 0..=P`, `graphs x N x N x D`.
    edge_eff: Vec<Vec<f32>>,
    buf: Vec<f32>,
}

impl PropCache {
    /// Edge logits of the last forward, `graphs x N (r) x N (s) x 2`.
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

    /// Forward `nodes` (`graphs x n x F`); the edge logits are [`PropCache::logits`].
    pub fn forward(&self, nodes: &[f32], graphs: usize, n: usize, c: &mut PropCache) {
        let (f, d, p) = (self.features(), self.hidden(), self.edge_prop.len());
        assert_eq!(nodes.len(), graphs * n * f, "PropNet node features");
        c.graphs = graphs;
        c.nodes = n;
        c.edge_prop.resize_with(p, Default::default);
        c.node_prop.resize_with(p, Default::default);
        c.node_eff.resize_with(p + 1, Vec::new);
        c.edge_eff.resize_with(p + 1, Vec::new);
        let (gn, gnn) = (graphs * n, graphs * n * n);
        c.node_eff[0] = self.node_enc.forward(nodes, gn, &mut c.node_enc).to_vec();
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
        c.edge_eff[0] = self.edge_enc.forward(&c.buf, gnn, &mut c.edge_enc).to_vec();
        for t in 0..p {
            c.buf.clear();
            for g in 0..graphs {
                for r in 0..n {
                    for s in 0..n {
                        let ne = &c.node_eff[t];
                        let e = ((g * n + r) * n + s) * d;
                        c.buf.extend_from_slice(&ne[(g * n + r) * d..(g * n + r + 1) * d]);
                        c.buf.extend_from_slice(&ne[(g * n + s) * d..(g * n + s + 1) * d]);
                        c.buf.extend_from_slice(&c.edge_eff[t][e..e + d]);
                    }
                }
            }
            let next = self.edge_prop[t].forward(&c.buf, gnn, &mut c.edge_prop[t]).to_vec();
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
            c.edge_eff[t + 1] = next;
            c.node_eff[t + 1] = self.node_prop.forward(&c.buf, gn, &mut c.node_prop[t]).to_vec();
        }
        c.buf.clear();
        for e in 0..gnn {
            c.buf.extend_from_slice(&c.edge_eff[p][e * d..(e + 1) * d]);
            c.buf.extend_from_slice(&c.edge_eff[0][e * d..(e + 1) * d]);
        }
        self.edge_pred.forward(&c.buf, gnn, &mut c.edge_pred);
    }

    /// Backpropagate `d_logits` (`graphs x N x N x 2`) through the last forward in `c`, adding
    /// the parameter gradients into `grads` (a [`PropNet::zeros_like`]). The node features are
    /// inputs the sender does not train (ToM2C detaches them, `model.py:889-891`): no gradient
    /// is returned for them.
    pub fn backward(&self, c: &mut PropCache, d_logits: &[f32], grads: &mut PropNet) {
        let (d, p) = (self.hidden(), self.edge_prop.len());
        let (graphs, n) = (c.graphs, c.nodes);
        let (gn, gnn) = (graphs * n, graphs * n * n);
        let mut d_in = vec![0.0; gnn * 2 * d];
        self.edge_pred.backward(
            &mut c.edge_pred,
            d_logits,
            Some(&mut grads.edge_pred.params),
            Some(&mut d_in),
        );
        // dL/d edge_eff^P and dL/d edge_enc (which is also edge_eff^0).
        let mut d_edge = vec![0.0; gnn * d];
        let mut d_edge_enc = vec![0.0; gnn * d];
        for e in 0..gnn {
            d_edge[e * d..(e + 1) * d].copy_from_slice(&d_in[e * 2 * d..e * 2 * d + d]);
            d_edge_enc[e * d..(e + 1) * d].copy_from_slice(&d_in[e * 2 * d + d..(e + 1) * 2 * d]);
        }
        let mut d_node = vec![0.0; gn * d]; // dL/d node_eff^{t+1}
        let mut d_node_enc = vec![0.0; gn * d];
        let mut d_np = vec![0.0; gn * 3 * d];
        let mut d_ep = vec![0.0; gnn * 3 * d];
        for t in (0..p).rev() {
            // node_eff^{t+1} = NodeProp([node_enc, node_eff^t, agg]).
            self.node_prop.backward(
                &mut c.node_prop[t],
                &d_node,
                Some(&mut grads.node_prop.params),
                Some(&mut d_np),
            );
            let mut d_prev_node = vec![0.0; gn * d];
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
                &d_edge,
                Some(&mut grads.edge_prop[t].params),
                Some(&mut d_ep),
            );
            let mut d_prev_edge = vec![0.0; gnn * d];
            for g in 0..graphs {
                for r in 0..n {
                    for s in 0..n {
                        let e = (g * n + r) * n + s;
                        let row = &d_ep[e * 3 * d..(e + 1) * 3 * d];
                        for k in 0..d {
                            d_prev_node[(g * n + r) * d + k] += row[k];
                            d_prev_node[(g * n + s) * d + k] += row[d + k];
                            d_prev_edge[e * d + k] = row[2 * d + k];
                        }
                    }
                }
            }
            d_node = d_prev_node;
            d_edge = d_prev_edge;
        }
        // node_eff^0 = node_enc, edge_eff^0 = edge_enc.
        for (a, b) in d_node_enc.iter_mut().zip(&d_node) {
            *a += b;
        }
        for (a, b) in d_edge_enc.iter_mut().zip(&d_edge) {
            *a += b;
        }
        self.node_enc.backward(
            &mut c.node_enc,
            &d_node_enc,
            Some(&mut grads.node_enc.params),
            None,
        );
        self.edge_enc.backward(
            &mut c.edge_enc,
            &d_edge_enc,
            Some(&mut grads.edge_enc.params),
            None,
        );
    }
}
